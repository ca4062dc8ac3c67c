"""End to end through corgidrp 5.1.1 (issue 33 §6): polstd's budget against corgidrp's Mueller-matrix solve.

For a set's plan (its dates and rolls, its calibrators' noise priced by the exposure model), R realizations
of the calibration frames are simulated here, independently of polstd's engine: each calibrator's true
(p, θ) drawn from its catalog errors, its normalized Stokes vector rotated by the roll (θ' = θ + PA_APER,
corgidrp's convention), through the true CGI Mueller matrix (the optical model), the analyzer's four
channels, the detector response (flat field and CTI per channel, shared by the calibrators at each roll) and
each channel's photometric noise.  corgidrp's ``generate_mueller_matrix_cal`` solves the matrix from the six
Stokes frames (three calibrators × two rolls) reading the file ``polstd export corgidrp`` writes; the target
(20 % at 30°, its own detector response and 1 % noise at each roll) is reconstructed with that matrix, its
LPF averaged over its two rolls.  polstd's budget runs at the same settings (sign plus, the corgidrp
reconstruction, the weak star as measured, the paper's draw).

Prints (or ``--json``): ``polstd_rmse_pp``, ``corgidrp_rmse_pp`` with their Monte Carlo errors and ``z``,
their difference in combined errors.  corgidrp is an optional extra: ``pip install '.[e2e]'``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ANALYZER = 0.5 * np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 0.0, 1.0], [1.0, 0.0, -1.0]])
TARGET_P_PCT, TARGET_PA_DEG = 20.0, 30.0
FLAT_PCT, CTI_PCT, TARGET_NOISE_PCT = 0.5, 1.0, 1.0
CFAM = {"1": "1F", "4": "4F"}


def corgidrp_modules():
    """corgidrp's modules, or a message saying how to get them."""
    try:
        import corgidrp
        from corgidrp import data, l2b_to_l3, mocks, pol
    except ImportError:
        sys.exit("corgidrp is not installed: pip install '.[e2e]' (corgidrp 5.1.1) and run this again")
    if corgidrp.__version__ != "5.1.1":
        print(f"note: corgidrp {corgidrp.__version__}, not 5.1.1", file=sys.stderr)
    return corgidrp, data, l2b_to_l3, mocks, pol


def template_frame(modules):
    """One Stokes frame as corgidrp's own pipeline makes it (its headers), to be filled per realization."""
    corgidrp, _, l2b_to_l3, mocks, pol = modules
    reference = Path(corgidrp.__file__).parent / "data" / "stellar_polarization_database.csv"
    frames = mocks.generate_mock_polcal_dataset(str(reference))
    frames = l2b_to_l3.split_image_by_polarization_state(l2b_to_l3.divide_by_exptime(frames))
    return pol.calc_stokes_unocculted(frames)[0]


def detector(rng, shape):
    return (1.0 + FLAT_PCT / 100.0 * rng.standard_normal(shape)) * (
        1.0 + CTI_PCT / 100.0 * rng.standard_normal(shape)
    )


def observe(mueller, p, theta_deg, f, eps):
    """Normalized (I, q, u) observed of a star of LPF p at θ' (arrays broadcast), channel response f, noise eps."""
    two = np.deg2rad(2.0 * theta_deg)
    stokes = np.stack([np.ones_like(p), p * np.cos(two), p * np.sin(two)])
    channels = np.einsum("jc,c...->j...", ANALYZER @ mueller, stokes)
    observed = f * channels + channels * eps
    intensity = 0.5 * observed.sum(axis=0)
    return intensity, (observed[0] - observed[1]) / intensity, (observed[2] - observed[3]) / intensity


def simulate_calibrations(plan, calibrators, mueller, n, rng):
    """Per realization: the six (q, u) the calibrators give and the target's (q, u) at its two rolls."""
    rolls = np.array(plan["member_rolls_deg"], dtype=float)  # (4, 2): three calibrators, then the target
    noise = np.array(plan["calibrator_noise_pct"]) / 100.0
    p = np.array([c["p_pct"] for c in calibrators])[:, None] / 100.0 + np.array(
        [c["p_err_pct"] for c in calibrators]
    )[:, None] / 100.0 * rng.standard_normal((3, n))
    theta = np.array([c["pa_deg"] for c in calibrators])[:, None] + np.array(
        [c["pa_err_deg"] for c in calibrators]
    )[:, None] * rng.standard_normal((3, n))
    cal = np.empty((3, 2, 2, n))
    target = np.empty((2, 2, n))
    for r in range(2):
        shared = detector(rng, (4, n))
        for k in range(3):
            eps = noise[k] * rng.standard_normal((4, n))
            _, q, u = observe(mueller, p[k], theta[k] + rolls[k, r], shared, eps)
            cal[k, r] = q, u
        eps_t = TARGET_NOISE_PCT / 100.0 * rng.standard_normal((4, n))
        _, q, u = observe(
            mueller,
            np.full(n, TARGET_P_PCT / 100.0),
            np.full(n, TARGET_PA_DEG + rolls[3, r]),
            detector(rng, (4, n)),
            eps_t,
        )
        target[r] = q, u
    return rolls, cal, target


def corgidrp_errors(modules, template, plan, calibrators, reference_file, cal, target, scenario, band):
    """Δp (fraction) per realization with corgidrp's matrix."""
    _, data, _, _, pol = modules
    rolls = np.array(plan["member_rolls_deg"], dtype=float)
    n = cal.shape[-1]
    out = np.empty(n)
    for i in range(n):
        frames = []
        for k, c in enumerate(calibrators):
            for r in range(2):
                frame = template.copy()
                frame.data = np.array([1.0, cal[k, r, 0, i], cal[k, r, 1, i], 0.0])
                frame.err = np.array([[0.0, 1e-4, 1e-4, 0.0]])
                frame.pri_hdr["TARGET"] = c["star"]
                frame.pri_hdr["PA_APER"] = float(np.mod(rolls[k, r], 360.0))
                frame.ext_hdr["FPAMNAME"] = "ND225" if scenario == "nd" else "HLC12_C2R1"
                frame.ext_hdr["CFAMNAME"] = CFAM[band]
                frames.append(frame)
        matrix = pol.generate_mueller_matrix_cal(
            data.Dataset(frames), path_to_pol_ref_file=reference_file, mode="all"
        )
        m = matrix.data
        lpf = []
        for r in range(2):
            offset = np.array([m[1, 0], m[2, 0]])
            block = np.array([[m[1, 1], m[1, 2]], [m[2, 1], m[2, 2]]])
            q, u = np.linalg.solve(block, target[r, :, i] - offset)
            lpf.append(math.hypot(q, u))
        out[i] = np.mean(lpf) - TARGET_P_PCT / 100.0
    return out


def rmse_and_error(dp: np.ndarray) -> tuple[float, float]:
    """RMSE (pp) and its Monte Carlo standard error from the sample of Δp²."""
    squares = (100.0 * dp) ** 2
    rmse = math.sqrt(float(squares.mean()))
    return rmse, float(squares.std(ddof=1) / math.sqrt(squares.size) / (2.0 * rmse))


def run(set_name: str, band: int, n: int, budget_n: int, seed: int) -> dict:
    import polstd
    from polstd.db import UnitOfWork
    from polstd.polarimetry.mueller import resolve_mueller
    from polstd.services.exports import export_corgidrp

    modules = corgidrp_modules()
    template = template_frame(modules)
    with tempfile.TemporaryDirectory() as tmp, polstd.Catalog(f"sqlite:///{Path(tmp) / 'e2e.sqlite'}") as cat:
        plan = cat.plan(set_name, band).to_dict()
        reference = str(
            export_corgidrp(UnitOfWork(cat._engine), band, str(Path(tmp) / "pol.csv"), [set_name])
        )
        rolls = plan["member_rolls"]
        budget = cat.budget(
            set_name,
            band,
            n=budget_n,
            seed=seed,
            sign="plus",
            reconstruction="corgidrp",
            weak_as_measured=True,
            weak_draw="paper",
            member_rolls_deg=tuple(tuple(r) for r in plan["member_rolls_deg"]),
            noise_cal_pct=tuple(plan["calibrator_noise_pct"]),
        ).to_dict()
        mueller = resolve_mueller("model", str(band)).matrix
        rng = np.random.default_rng(seed)
        start = time.perf_counter()
        _, cal, target = simulate_calibrations(plan, plan["calibrators"], mueller, n, rng)
        dp = corgidrp_errors(
            modules, template, plan, plan["calibrators"], reference, cal, target, set_name, str(band)
        )
        elapsed = time.perf_counter() - start
    corgidrp_rmse, corgidrp_se = rmse_and_error(dp)
    total = budget["total"]
    polstd_rmse, polstd_se = total["rmse_pp"], total["rmse_se_pp"]
    return {
        "set": set_name,
        "band": band,
        "member_rolls": rolls,
        "calibrator_noise_pct": plan["calibrator_noise_pct"],
        "realizations": n,
        "polstd_realizations": budget_n,
        "polstd_rmse_pp": polstd_rmse,
        "polstd_rmse_se_pp": polstd_se,
        "corgidrp_rmse_pp": corgidrp_rmse,
        "corgidrp_rmse_se_pp": corgidrp_se,
        "z": (corgidrp_rmse - polstd_rmse) / math.hypot(corgidrp_se, polstd_se),
        "corgidrp_seconds": elapsed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--set", default="fpm", dest="set_name")
    parser.add_argument("--band", type=int, default=1)
    parser.add_argument("-n", type=int, default=2000, help="realizations solved by corgidrp")
    parser.add_argument("--budget-n", type=int, default=100_000, help="polstd's budget realizations")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if not 10 <= args.n <= 100_000:
        sys.exit(f"-n must be within 10..100,000, got {args.n}")
    result = run(args.set_name, args.band, args.n, args.budget_n, args.seed)
    if args.json:
        print(json.dumps(result))
        return
    print(
        f"set {result['set']} Band {result['band']}: polstd {result['polstd_rmse_pp']:.3f} ± "
        f"{result['polstd_rmse_se_pp']:.3f} pp (N = {args.budget_n:,}); corgidrp {result['corgidrp_rmse_pp']:.3f} ± "
        f"{result['corgidrp_rmse_se_pp']:.3f} pp (R = {args.n:,}, {result['corgidrp_seconds']:.0f} s); "
        f"z = {result['z']:+.2f}"
    )


if __name__ == "__main__":
    main()
