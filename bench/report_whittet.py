"""Real-data check: polstd's K-free fits of Whittet et al. (1992) against the published fits.

Prints the agreement (fraction within 2σ, median difference) and the
outliers with their position-angle rotation across the bands.  Run with
``python bench/report_whittet.py [--spectra DIR]``; the README quotes it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from polstd.catalog.published_comparison import compare_whittet, summarize
from polstd.catalog.whittet import read_whittet1992
from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.passbands import FilterLibrary
from polstd.polarimetry.spectra import KuruczGrid

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--catalog", default=str(SHARED / "literature" / "whittet1992.csv"))
    parser.add_argument("--spectra", default=str(SHARED / "spectra" / "kurucz91_logg45"))
    args = parser.parse_args()
    factory = DesignFactory(FilterLibrary(), KuruczGrid(args.spectra))
    comparisons = compare_whittet(read_whittet1992(args.catalog), factory)
    statuses = {}
    for c in comparisons:
        statuses[c.fit.status] = statuses.get(c.fit.status, 0) + 1
    print(f"{len(comparisons)} stars; fit statuses {statuses}")
    for key, s in summarize(comparisons).items():
        print(
            f"{key:14s} n={s['n']:3d}  within 2σ: {100 * s['within_2sigma']:5.1f} %  median difference "
            f"{s['median_difference']:+.3f}  median |pull| {s['median_abs_pull']:.2f}"
        )
    print("\noutliers (|pull| ≥ 2 in any parameter, or no free λmax), with the PA spread across bands:")
    for c in comparisons:
        pulls = c.pulls
        worst = max((abs(v) for v in pulls.values() if v is not None), default=0)
        if worst >= 2 or c.fit.status != "ok":
            f = c.fit
            print(
                f"  {c.name:22s} bands {c.n_bands}  ours p {f.p_max:.2f} λ {f.lambda_max_nm:.0f} K {f.k:.2f}"
                f" | published p {c.published['p_max']} λ {c.published['lambda_max_nm']:.0f} K {c.published['K']}"
                f" | pulls "
                + ", ".join(f"{k} {v:+.1f}" for k, v in pulls.items() if v is not None)
                + f" | PA spread {c.pa_spread_deg:.0f}°, PA χ²ν {c.pa_chi2_red:.1f}"
            )
    rotating = [c for c in comparisons if c.pa_chi2_red > 4]
    outliers = [
        c for c in comparisons if max((abs(v) for v in c.pulls.values() if v is not None), default=0) >= 2
    ]
    both = [c for c in outliers if c.pa_chi2_red > 4]
    print(
        f"\n{len(rotating)} stars rotate in PA across the bands (PA χ²ν > 4); {len(both)} of the "
        f"{len(outliers)} outliers are among them; median PA χ²ν of outliers "
        f"{np.median([c.pa_chi2_red for c in outliers]) if outliers else float('nan'):.1f}, of the others "
        f"{np.median([c.pa_chi2_red for c in comparisons if c not in outliers]):.1f}"
    )


if __name__ == "__main__":
    main()
