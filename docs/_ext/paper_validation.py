"""Every line of Mizuki et al. (2026) Tables 3 and 4 next to polstd's, regenerated at each docs build.

The paper's numbers are transcribed below (:data:`PAPER`); polstd's come from running the built-in sets
through :meth:`polstd.Catalog.budget` with the documented defaults (N = 100,000, seed 2026, target 20 % at
30°) on a fresh catalog.  Each line gets the note that explains its difference (:data:`NOTES`), chosen by
:func:`note_for`; a note says so when a difference is not understood.  The Sphinx hook writes
``_generated/paper_tables.md``, included by ``validation.md``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

#: The twelve lines of the paper's budget tables, in order, and polstd's (term, member index) for each.
ROWS = (
    ("Calibrator LPF", "calibrator_lpf", 0),
    ("", "calibrator_lpf", 1),
    ("", "calibrator_lpf", 2),
    ("Calibrator PA", "calibrator_pa", 0),
    ("", "calibrator_pa", 1),
    ("", "calibrator_pa", 2),
    ("Flat fielding error", "flat_field", None),
    ("CTI error", "cti", None),
    ("Phot. noise on target", "target_noise", None),
    ("Phot. noise on calibrators", "calibrator_noise", 0),
    ("", "calibrator_noise", 1),
    ("", "calibrator_noise", 2),
)

#: Mizuki et al. (2026) Table 3 (Band 1: Zellem+22, FPM, ND) and Table 4 (Band 4: FPM, ND): for each column
#: the CBE and LPF rms (pp) of the twelve lines, then the total rms and offset.  None: the paper leaves the
#: cell empty (Zellem+22 gives one rms per group of three).
PAPER = {
    ("zellem22", 1): {
        "cbe": (
            "0 ± 0",
            "2.7 ± 0.1",
            "4.3 ± 0.1",
            "30 ± 0",
            "91 ± 1",
            "32 ± 1",
            "0.50",
            "1.0",
            "1.00",
            "0.10",
            "0.10",
            "0.10",
        ),
        "rms": (None, 0.36, None, None, 0.36, None, 0.35, 0.71, 0.51, 0.70, 0.58, 0.58),
        "total": 1.66,
        "offset": 0.00,
    },
    ("fpm", 1): {
        "cbe": (
            "0.10 ± 0.02",
            "4.15 ± 0.20",
            "6.73 ± 0.13",
            "78.70 ± 6.50",
            "64.90 ± 0.20",
            "126.93 ± 0.90",
            "0.50",
            "1.00",
            "1.00",
            "0.33",
            "0.33",
            "0.33",
        ),
        "rms": (0.31, 0.99, 0.50, 0.31, 0.32, 0.46, 0.51, 0.88, 0.65, 0.60, 0.52, 0.41),
        "total": 1.81,
        "offset": -0.31,
    },
    ("nd", 1): {
        "cbe": (
            "0.10 ± 0.04",
            "2.44 ± 0.06",
            "8.08 ± 0.05",
            "105.36 ± 10.32",
            "116.76 ± 0.60",
            "131.24 ± 0.69",
            "0.50",
            "1.00",
            "1.00",
            "0.33",
            "0.33",
            "0.33",
        ),
        "rms": (0.48, 0.65, 0.49, 0.47, 0.52, 0.53, 0.62, 0.94, 0.74, 0.88, 0.84, 0.52),
        "total": 1.74,
        "offset": -0.43,
    },
    ("fpm", 4): {
        "cbe": (
            "0.08 ± 0.02",
            "3.11 ± 0.21",
            "6.29 ± 0.17",
            "78.70 ± 6.50",
            "64.90 ± 0.20",
            "126.93 ± 0.90",
            "0.50",
            "1.00",
            "1.00",
            "0.33",
            "0.33",
            "0.33",
        ),
        "rms": (0.32, 1.37, 0.65, 0.32, 0.33, 0.47, 0.54, 0.93, 0.69, 0.73, 0.65, 0.44),
        "total": 2.25,
        "offset": -0.28,
    },
    ("nd", 4): {
        "cbe": (
            "0.09 ± 0.03",
            "2.29 ± 0.07",
            "6.94 ± 0.09",
            "105.36 ± 10.32",
            "116.76 ± 0.60",
            "131.24 ± 0.69",
            "0.50",
            "1.00",
            "1.00",
            "0.33",
            "0.33",
            "0.33",
        ),
        "rms": (0.45, 0.76, 0.52, 0.43, 0.48, 0.51, 0.61, 0.97, 0.74, 0.92, 0.87, 0.52),
        "total": 1.92,
        "offset": -0.39,
    },
}

#: The notes written at every build from computations (:func:`computed_notes`), not here.
COMPUTED_NOTES = ("W", "R", "C", "D")

NOTES = {
    "N": (
        "**ND's members are observed on dates of their own.** Its polarized stars are 14.4° apart in PA: one "
        "common roll cannot put them on the Q and U axes (it leaves them 31° off in 2θ′, beyond the 22.5° "
        "of polstd's rule), so polstd's default follows the paper's rule per member and observes each on the "
        "date whose nominal roll puts it on its axis (the rolls line). In one common roll "
        "(`polstd budget nd --geometry common`) their Stokes vectors are nearly parallel, the noisy "
        "calibration matrix is sometimes nearly singular and the RMSE does not converge (the tests check "
        "both: `tests/integration/test_budget_geometry.py`). The paper does not say which geometry it used."
    ),
    "Z": (
        "**Zellem et al. (2022)** is the paper's quotation of an earlier study; its CBE column is reproduced "
        "exactly (the built-in set `zellem22`), but its geometry is not stated. Zellem+22 gives one LPF rms "
        "per group of three calibrator lines; polstd's three lines of a group are shown against it. Its "
        "calibrator-noise lines (0.70/0.58/0.58 pp for 0.10 % noise) are 2.5-20× polstd's "
        "(0.15/0.03/0.23 pp): not understood — a per-exposure rather than per-combined-observation noise, or "
        "fewer frames, would raise them, but the paper does not say; this is the main reason polstd's total "
        "(1.07 pp) is below theirs (1.66 pp)."
    ),
    "P": (
        "The paper's budget table gives HD 175634 as 105.36 ± 10.32°, its Table 1 as 105.5 ± 10.4° (and "
        "0.10 ± 0.04 % vs 0.104 ± 0.039 %); polstd uses Table 1, the published values of the built-in set."
    ),
}


def note_for(set_name: str, term: str, index: int | None) -> str:
    """The notes that explain the difference of one line (letters of :data:`NOTES`)."""
    if set_name == "zellem22":
        return "Z, D" if term in ("flat_field", "cti", "target_noise") else "Z"
    notes = ["N"] if set_name == "nd" else []
    if index == 0:
        notes.append("C" if term == "calibrator_noise" else "W")
        if set_name == "nd" and term == "calibrator_pa":
            notes.append("P")
    elif term in ("flat_field", "cti", "target_noise"):
        notes.append("D")
    else:
        notes.append("R")
    return ", ".join(notes)


def _fmt(value: float | None, digits: int = 2) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def _line(report: dict, term: str, index: int | None) -> dict:
    stars = [c["star"] for c in report["config"]["calibrators"]]
    wanted = None if index is None else stars[index]
    return next(t for t in report["terms"] if t["term"] == term and t["star"] == wanted)


def column_table(set_name: str, band: int, report: dict) -> str:
    """One column of the paper (a set in a band): every line, the paper's and polstd's values, the note."""
    paper = PAPER[(set_name, band)]
    out = [
        "| Error term | CBE (paper) | CBE (polstd) | LPF rms paper [pp] | LPF rms polstd [pp] | polstd − paper |"
        " notes |",
        "|---|---|---|---|---|---|---|",
    ]
    group = ""
    for k, (label, term, index) in enumerate(ROWS):
        group = label or group
        line = _line(report, term, index)
        star = f" ({line['star']})" if line["star"] else ""
        rms = paper["rms"][k]
        diff = "" if rms is None else f"{line['rmse_pp'] - rms:+.2f}"
        out.append(
            f"| {group}{star} | {paper['cbe'][k]} | {line['input']} | {_fmt(rms)} | {_fmt(line['rmse_pp'])} "
            f"| {diff} | {note_for(set_name, term, index)} |"
        )
    total = report["total"]
    converged = "" if total["rmse_se_pp"] < 0.1 * total["rmse_pp"] else " (not converged)"
    out.append(
        f"| **Total LPF rms** | | | {_fmt(paper['total'])} | {_fmt(total['rmse_pp'])} ± "
        f"{_fmt(total['rmse_se_pp'])}{converged} | {total['rmse_pp'] - paper['total']:+.2f} | "
        f"{'N' if set_name == 'nd' else ('Z' if set_name == 'zellem22' else 'W, R, C')} |"
    )
    out.append(
        f"| **Total LPF offset** | | | {paper['offset']:+.2f} | {total['bias_pp']:+.2f} | "
        f"{total['bias_pp'] - paper['offset']:+.2f} | W |"
    )
    out.append(
        f"| median [16 %, 84 %] | | | | {total['median_pp']:+.2f} [{total['p16_pp']:+.2f}, "
        f"{total['p84_pp']:+.2f}] | | |"
    )
    out.append(f"| fraction with \\|Δp\\| > 5 pp | | | | {100 * total['fraction_beyond_5pp']:.2f} % | | |")
    config = report["config"]
    rolls = ", ".join(f"{r:.1f}°" for r in config["rolls_deg"])
    if config["member_rolls_deg"]:  # each member on its own date (the default geometry's rule per member)
        rolls = "; ".join(
            f"{c['star']} {d}: " + ", ".join(f"{r:.1f}°" for r in member)
            for c, d, member in zip(
                config["calibrators"], config["member_dates"], config["member_rolls_deg"], strict=False
            )
        )
    out.append(
        f"| rolls; cond(X) | | | | {rolls}; {report['diagnostics']['condition_number_x'][0]:.0f} | | |"
    )
    return "\n".join(out)


COLUMNS = (
    ("zellem22", 1, "Table 3, Zellem et al. (2022) scenario, Band 1"),
    ("fpm", 1, "Table 3, FPM, Band 1"),
    ("nd", 1, "Table 3, ND, Band 1"),
    ("fpm", 4, "Table 4, FPM, Band 4"),
    ("nd", 4, "Table 4, ND, Band 4"),
)


def generate(n: int = 100_000, seed: int = 2026) -> str:
    """The whole comparison as Markdown (runs the five budgets on a fresh temporary catalog)."""
    import polstd

    with (
        tempfile.TemporaryDirectory() as tmp,
        polstd.Catalog(f"sqlite:///{Path(tmp) / 'paper.sqlite'}") as cat,
    ):
        parts = [
            f"polstd {polstd.__version__}; N = {n:,} realizations per run, seed {seed}, target 20 % at "
            f"30°, each set's defaults (dither, calibrator noise), published values.\n"
        ]
        for set_name, band, title in COLUMNS:
            # the paper draws every calibrator, the weak one included, as p ~ N(p, σp) and θ ~ N(θ, σθ)
            report = cat.budget(set_name, band=band, n=n, seed=seed, weak_draw="paper").to_dict()
            parts.append(f"### {title}\n\n{column_table(set_name, band, report)}\n")
        parts.append(detector_response_table(cat, seed))
        notes = {**NOTES, **computed_notes(cat, seed)}
    parts.append("### Notes\n")
    parts += [f"**{key}.** {text}\n" for key, text in notes.items()]
    return "\n".join(parts)


def detector_response_table(cat, seed: int, n: int = 20_000) -> str:
    """The budget's sensitivity to the detector-response model (computed here, at every build)."""
    rows = [
        "### The detector response between visits",
        "",
        "The paper's budget shares one detector response (flat field 0.5 %, CTI 1 % per channel) at each roll "
        "among the three calibrators (they are imaged on the same region). Drawn for each calibrator's visit "
        f"instead (`--detector-response per-visit`), with the same inputs (N = {n:,}, seed {seed}):",
        "",
        "| set | band | shared: total rms [pp] | > 5 pp | per visit: total rms [pp] | > 5 pp | "
        f"window of {WINDOW_DAYS:g} d: total rms [pp] (groups) |",
        "|---|---|---|---|---|---|---|",
    ]
    for set_name in ("fpm", "nd"):
        for band in (1, 4):
            shared, each, window = (
                cat.budget(set_name, band=band, n=n, seed=seed, detector_response=model).to_dict()
                for model in ("shared", "per-visit", f"window:{WINDOW_DAYS:g}")
            )
            shared, each, groups, window = (
                shared["total"],
                each["total"],
                window["config"]["detector_groups"],
                window["total"],
            )
            rows.append(
                f"| {set_name} | {band} | {shared['rmse_pp']:.2f} | {100 * shared['fraction_beyond_5pp']:.1f} % | "
                f"{each['rmse_pp']:.3g} | {100 * each['fraction_beyond_5pp']:.1f} % | {window['rmse_pp']:.3g} "
                f"({'/'.join(str(g) for g in groups)}) |"
            )
    rows += [
        "",
        "A response that differs between the calibrators' visits by the flat-field and CTI errors does not "
        "cancel in the calibration: the budget is then dominated by it, whatever the geometry (`polstd plan "
        "--detector-response per-visit` optimizes under it). A window (`--detector-response window:DAYS`) shares "
        "the response among the members whose visits lie within DAYS of each other (groups by first appearance: "
        "0/0/0 is shared, 0/1/2 per visit; one common roll has no dates, hence one group), and `polstd plan` "
        "chooses dates under it. polstd keeps the shared response as its default (the paper's assumption: the "
        "same detector region, a response stable between visits); the numbers above are what the assumption is "
        "worth.",
        "",
    ]
    return "\n".join(rows)


#: The window of the detector-response table (days).
WINDOW_DAYS = 30.0

#: The targets searched for the one that best reproduces the paper's calibrator lines (the paper states none).
TARGET_P_GRID = (5.0, 10.0, 15.0, 20.0, 25.0)
TARGET_PA_GRID = tuple(2.5 * k for k in range(72))
#: The six calibrator lines (LPF and PA of each member): rows 0-5 of :data:`ROWS`.
CALIBRATOR_ROWS = range(6)


def weak_offsets(cat, set_name: str, band: int) -> tuple[float, float]:
    """The weak-star offset (pp) with every error off, over the 12 target PAs at 20 %: its least and greatest.
    Deterministic (no draw at all: the engine on the nominal values), at the set's default geometry."""
    from dataclasses import replace

    from polstd.budget.configuration import BudgetRequest
    from polstd.budget.engine import ErrorDraws, lpf_error
    from polstd.budget.targets import DEFAULT_PA_GRID_DEG
    from polstd.services.budget_runs import prepare_budget

    inputs = prepare_budget(cat._uow(), BudgetRequest(set_name=set_name, band=band)).engine_inputs
    offsets = [
        100.0 * float(lpf_error(replace(inputs, target_pa_deg=pa), ErrorDraws(n=1))[0])
        for pa in DEFAULT_PA_GRID_DEG
    ]
    return min(offsets), max(offsets)


def best_target(cat, set_name: str, band: int, seed: int, n: int = 20_000) -> dict:
    """The target (p, PA) whose six calibrator lines come closest to the paper's (least sum of squares)."""
    report = cat.budget(
        set_name,
        band=band,
        n=n,
        seed=seed,
        weak_draw="paper",
        target_p_pct=",".join(f"{p:g}" for p in TARGET_P_GRID),
        target_pa_deg=",".join(f"{pa:g}" for pa in TARGET_PA_GRID),
    ).to_dict()
    paper = [PAPER[(set_name, band)]["rms"][k] for k in CALIBRATOR_ROWS]
    best = None
    for point in report["targets"]:
        point["config"]["calibrators"] = report["config"]["calibrators"]
        ours = [_line(point, ROWS[k][1], ROWS[k][2])["rmse_pp"] for k in CALIBRATOR_ROWS]
        cost = sum((a - b) ** 2 for a, b in zip(ours, paper, strict=True))
        if best is None or cost < best["cost"]:
            best = {
                "cost": cost,
                "p": point["config"]["target_p_pct"],
                "pa": point["config"]["target_pa_deg"],
                "ours": ours,
                "lines": [_line(point, term, index)["rmse_pp"] for _, term, index in ROWS],
            }
    assert best is not None
    best["paper"] = paper
    best["within"] = sum(abs(a - b) <= 0.05 for a, b in zip(best["ours"], paper, strict=True))
    return best


def roll_check(cat, set_name: str, band: int, seed: int, n: int = 20_000) -> tuple[float, float, float]:
    """The second calibrator's LPF line (pp) at the chosen common roll and at that roll + 30°, and the roll."""
    first = cat.budget(set_name, band=band, n=n, seed=seed, geometry="common").to_dict()
    roll = first["config"]["nominal_roll_deg"]
    other = cat.budget(set_name, band=band, n=n, seed=seed, nominal_roll_deg=roll + 30.0).to_dict()
    return _line(first, "calibrator_lpf", 1)["rmse_pp"], _line(other, "calibrator_lpf", 1)["rmse_pp"], roll


def _inside(value: float, low: float, high: float) -> str:
    return "within that range" if low <= value <= high else "outside it"


#: The lines notes C and D are about: the weak star's photometric noise; flat field, CTI and target noise.
NOISE_ROW = 9
DETECTOR_ROWS = (6, 7, 8)


def target_dependence(cat, seed: int, n: int = 20_000) -> dict[str, dict]:
    """Per scenario (Band 1): the lines of notes C and D at 20 %/30° and at the best-fitting target of note R,
    with the paper's."""
    out = {}
    for set_name in ("fpm", "nd"):
        default = cat.budget(set_name, band=1, n=n, seed=seed, weak_draw="paper").to_dict()
        best = best_target(cat, set_name, 1, seed)
        paper = PAPER[(set_name, 1)]["rms"]
        out[set_name] = {
            "best": best,
            "rows": {
                k: (_line(default, ROWS[k][1], ROWS[k][2])["rmse_pp"], best["lines"][k], paper[k])
                for k in (NOISE_ROW, *DETECTOR_ROWS)
            },
        }
    return out


def _row_text(label: str, values: tuple[float, float, float]) -> str:
    at_default, at_best, paper = values
    return (
        f"{label} {at_default:.2f} pp at 20 %/30° and {at_best:.2f} pp at the best-fitting target against the "
        f"paper's {paper:.2f} (difference {at_default - paper:+.2f} → {at_best - paper:+.2f})"
    )


def notes_c_and_d(dependence: dict[str, dict]) -> dict[str, str]:
    """Notes C and D from :func:`target_dependence`: how much of each difference the target accounts for."""
    c_parts, d_parts = [], []
    for set_name, data in dependence.items():
        best = data["best"]
        where = f"{set_name} ({best['p']:g} % at {best['pa']:g}°)"
        c_parts.append(f"{where}: " + _row_text("the weak star's line", data["rows"][NOISE_ROW]))
        d_parts.append(
            f"{where}: "
            + "; ".join(
                _row_text(label, data["rows"][k])
                for label, k in zip(("flat field", "CTI", "target noise"), DETECTOR_ROWS, strict=True)
            )
        )
    return {
        "C": (
            "**Calibrator photometric noise on the weak star.** The weak star fixes the instrumental-polarization "
            "column of M, and its noise enters with the weight of the target's decomposition, which depends on "
            "the target. Computed here (N = 20,000, Band 1) at the default target and at the target that best "
            "reproduces the paper's calibrator lines (note R): " + "; ".join(c_parts) + ". Whatever of the "
            "difference remains at the best-fitting target is not explained by the target."
        ),
        "D": (
            "**Detector and target terms.** The same computation for the flat-field, CTI and target-noise "
            "lines: "
            + " — ".join(d_parts)
            + ". Whatever remains at the best-fitting target is not explained "
            "by the target; the Zellem+22 column (note Z) has its own geometry."
        ),
    }


def computed_notes(cat, seed: int) -> dict[str, str]:
    """Notes W, R, C and D from computations run here (the paper's other explanations stay as written)."""
    fpm_low, fpm_high = weak_offsets(cat, "fpm", 1)
    nd_low, nd_high = weak_offsets(cat, "nd", 1)
    same, turned, roll = roll_check(cat, "fpm", 1, seed)
    lines = []
    dependence = target_dependence(cat, seed)
    for set_name in ("fpm", "nd"):
        best = dependence[set_name]["best"]
        pairs = ", ".join(f"{a:.2f}/{b:.2f}" for a, b in zip(best["ours"], best["paper"], strict=True))
        lines.append(
            f"{set_name} Band 1: {best['p']:g} % at {best['pa']:g}°, {best['within']} of the 6 lines within 0.05 pp "
            f"(polstd/paper: {pairs})"
        )
    return {
        "W": (
            "**The weak-star offset.** The weak star is treated as unpolarized in the reconstruction while its "
            "measured polarization is simulated. With every error off the instrument matrix cancels, and a common "
            "roll rotates every Stokes vector alike, so neither changes this offset: it depends on the target and "
            "on the members' relative rolls. Computed here with every error off, at 20 % over the 12 target PAs "
            f"and the default geometry: {fpm_low:+.2f} to {fpm_high:+.2f} pp (FPM, Band 1; the paper: "
            f"{PAPER[('fpm', 1)]['offset']:+.2f}, {_inside(PAPER[('fpm', 1)]['offset'], fpm_low, fpm_high)}), "
            f"{nd_low:+.2f} to {nd_high:+.2f} pp (ND, Band 1, each member on its own date; the paper: "
            f"{PAPER[('nd', 1)]['offset']:+.2f}, {_inside(PAPER[('nd', 1)]['offset'], nd_low, nd_high)}). The "
            "paper states neither its target nor its rolls."
        ),
        "R": (
            "**Calibrator lines and the target.** The calibrator LPF and PA lines depend little on the roll: "
            f"TYC 3152-569-1's LPF line is {same:.3f} pp at polstd's common roll ({roll:.1f}°) and {turned:.3f} pp "
            "30° further (the same seed). They depend on the target, which the paper does not state. Searched "
            f"here over p = {', '.join(f'{p:g}' for p in TARGET_P_GRID)} % and PA every 2.5°, the target that best "
            "reproduces the paper's six calibrator lines (N = 20,000): " + "; ".join(lines) + "."
        ),
        **notes_c_and_d(dependence),
    }


def write(app) -> None:
    """Sphinx ``builder-inited`` hook: write ``_generated/paper_tables.md``."""
    target = Path(app.srcdir) / "_generated" / "paper_tables.md"
    target.parent.mkdir(exist_ok=True)
    target.write_text(generate())


def setup(app):
    app.connect("builder-inited", write)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
