"""Real-data check: do polstd's prediction errors cover the truth?  Whittet et al. (1992), V alone vs all bands.

Each Whittet star with a V measurement and a λmax its bands constrain is fitted twice: from its V point
alone (λmax and K from the interstellar prior, as polstd does for a star measured in one band) and from all
its bands.  The V-only CGI Band 4 prediction should lie within 2σ (3σ) of the all-band one for about 95 %
(99.7 %) of the stars if its σ were exact; the issue's bar is 80 % (90 %).  Whittet's sample is rich in dense
sight lines (λmax 350-1150 nm), so this is a hard test.  Three priors are compared in the same run: the
adopted one (545 ± 100 nm), the diffuse-ISM one of Serkowski, Mathewson & Ford (1975, 545 ± 65 nm), and the
baseline of polstd 0.1.0 (λmax fixed at 550 nm, K fixed: emulated by a prior of negligible width).

Prints the fractions, every star's line (name, bands, all-band λmax, both predictions, the pull), and writes
the figure quoted in README (``--figure``, default docs/figures/whittet_band4_coverage.png).
Run with ``python bench/report_coverage.py``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from polstd.catalog.published_comparison import band4_coverage, coverage_fractions
from polstd.catalog.whittet import read_whittet1992
from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.passbands import FilterLibrary
from polstd.polarimetry.serkowski import ADOPTED_PRIOR, DIFFUSE_ISM_PRIOR, InterstellarPrior
from polstd.polarimetry.spectra import KuruczGrid

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
REPO = Path(__file__).resolve().parents[1]
BASELINE = InterstellarPrior(550.0, 1e-3, 1e-4, "λmax fixed at 550 nm, K = 1.15 (polstd 0.1.0 baseline)")


def _figure(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    lam = np.array([r.lambda_max_nm for r in rows])
    pulls = np.array([r.pull for r in rows])
    left.scatter(lam, pulls, s=14, c="C0")
    for level, style in ((2, "--"), (3, ":")):
        left.axhline(level, color="0.4", ls=style, lw=1)
        left.axhline(-level, color="0.4", ls=style, lw=1)
    left.set_xlabel("all-band λmax (nm)")
    left.set_ylabel("(V-only − all-band) / σ(V-only), Band 4")
    left.set_title("Pull of the V-only Band 4 prediction")
    right.hist(np.clip(pulls, -6, 6), bins=np.arange(-6, 6.5, 0.5), color="C0", alpha=0.8)
    right.set_xlabel("pull (clipped at ±6)")
    right.set_ylabel("stars")
    fractions = coverage_fractions(rows)
    right.set_title(
        f"{fractions['n']} Whittet stars: {100 * fractions['within_2sigma']:.0f} % within 2σ, "
        f"{100 * fractions['within_3sigma']:.0f} % within 3σ",
        fontsize=9,
    )
    fig.suptitle(f"Prior {ADOPTED_PRIOR.reference}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--catalog", default=str(SHARED / "literature" / "whittet1992.csv"))
    parser.add_argument("--spectra", default=str(SHARED / "spectra" / "kurucz91_logg45"))
    parser.add_argument("--figure", default=str(REPO / "docs" / "figures" / "whittet_band4_coverage.png"))
    args = parser.parse_args()
    stars = read_whittet1992(args.catalog)
    factory = DesignFactory(FilterLibrary(), KuruczGrid(args.spectra))
    results = {
        prior: band4_coverage(stars, factory, prior) for prior in (ADOPTED_PRIOR, DIFFUSE_ISM_PRIOR, BASELINE)
    }
    print(
        "V-only vs all-band CGI Band 4 predictions, Whittet et al. (1992); bar: ≥ 80 % within 2σ, ≥ 90 % within 3σ"
    )
    print(f"{'prior':62s} {'n':>4s} {'2σ':>6s} {'3σ':>6s} {'2σ comb.':>9s} {'3σ comb.':>9s}")
    for prior, rows in results.items():
        f = coverage_fractions(rows)
        print(
            f"{prior.reference:62s} {f['n']:4d} {100 * f['within_2sigma']:5.1f}% {100 * f['within_3sigma']:5.1f}% "
            f"{100 * f['within_2sigma_combined']:8.1f}% {100 * f['within_3sigma_combined']:8.1f}%"
        )
    print("(σ: the V-only prediction's; 'comb.': V-only and all-band σ in quadrature)\n")
    print(f"every star, adopted prior {ADOPTED_PRIOR.reference}:")
    print(f"{'star':24s} {'bands':>5s} {'λmax':>6s} {'p4 V-only':>15s} {'p4 all bands':>15s} {'pull':>6s}")
    for r in sorted(results[ADOPTED_PRIOR], key=lambda r: -abs(r.pull)):
        print(
            f"{r.name:24s} {r.n_bands:5d} {r.lambda_max_nm:6.0f} {r.p4_v:7.3f} ± {r.p4_v_err:5.3f} "
            f"{r.p4_all:7.3f} ± {r.p4_all_err:5.3f} {r.pull:+6.2f}"
        )
    _figure(results[ADOPTED_PRIOR], Path(args.figure))
    print(f"\nfigure: {args.figure}")


if __name__ == "__main__":
    main()
