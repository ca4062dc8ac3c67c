"""Ranking calibrator triplets of a candidate pool by their LPF error budget (pure).

1. Every triplet (one weak, two polarized) whose three members Roman can
   observe on a common date in the range (so the rolls are achievable then).
2. Screening: the first-order budget of every triplet at once
   (:mod:`polstd.budget.screening`), each at the nominal roll of the
   axis-alignment criterion and its ±15° offsets.
3. The best ``confirm`` triplets by screening are run through the full Monte
   Carlo (every term and the joint run) and ranked by its total RMSE; the
   screening estimate is shown beside it.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from polstd.budget.configuration import DEFAULT_ROLL_OFFSETS_DEG
from polstd.budget.engine import run_budget
from polstd.budget.geometry import calibration_matrix, choose_nominal_roll, condition_number
from polstd.budget.inputs import ROLES, BudgetInputs, Calibrator, reconstruction_p_frac
from polstd.budget.screening import alignment_roll_deg, batch_inputs, screen
from polstd.errors import InputError
from polstd.observing.periods import day_of
from polstd.polarimetry.mueller import resolve_mueller
from polstd.progress import StageProgress, report

#: Triplets screened at once (memory: ~100 engine arrays of this length).
SCREEN_CHUNK = 100_000


@dataclass(frozen=True)
class PoolMember:
    """A candidate of the pool: its role in a set and its values in the band (percent, degrees)."""

    name: str
    role: str
    p_pct: float
    p_err_pct: float
    pa_deg: float
    pa_err_deg: float
    #: Flags of the member's current fit (variable, poor_fit) and the filters it has been measured in.
    flags: tuple[str, ...] = ()
    bands_measured: int = 0

    @classmethod
    def of(cls, calibrator: Calibrator) -> PoolMember:
        """A set member's values as a pool member (no flags)."""
        c = calibrator
        return cls(c.name, c.role, c.p_pct, c.p_err_pct, c.pa_deg, c.pa_err_deg)

    def as_calibrator(self, role: str) -> Calibrator:
        return Calibrator(self.name, role, self.p_pct, self.p_err_pct, self.pa_deg, self.pa_err_deg)


def default_template(band: str, detector_response: str = "shared") -> BudgetInputs:
    """The defaults of ``polstd budget`` (noise 0.33 % / 1 %, flat 0.5 %, CTI 1 %, target 20 % at 30°), with the
    calibrators' ``detector_response`` model."""
    placeholder = (
        Calibrator("w", "weak", 0.1, 0.01, 0.0, 1.0),
        Calibrator("a", "polarized", 3.0, 0.1, 0.0, 1.0),
        Calibrator("b", "polarized", 3.0, 0.1, 45.0, 1.0),
    )
    return BudgetInputs(
        placeholder, resolve_mueller("model", band).matrix, (0.0, 30.0), detector_response=detector_response
    )


#: The most triplets a suggestion screens unless told otherwise (``max_triplets``): about ten minutes of
#: screening on a 2-core machine (docs/performance.md); memory does not depend on it (blocks).
DEFAULT_MAX_TRIPLETS = 20_000_000


def pair_members(pair: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The (a, b), a < b, of pair numbers ``pair`` in the row-major order of ``np.triu_indices(n, k=1)``,
    computed (the table of all pairs of 40,000 stars would take 13 GB)."""
    pair = np.asarray(pair, dtype=np.int64)
    a = n - 2 - np.floor(np.sqrt(-8.0 * pair + 4.0 * n * (n - 1) - 7) / 2.0 - 0.5).astype(np.int64)
    b = pair + a + 1 - n * (n - 1) // 2 + (n - a) * (n - a - 1) // 2
    return a, b


def count_triplets(n_weak: int, n_polarized: int) -> int:
    """Triplets of a pool: one weak star and a pair of polarized ones."""
    return n_weak * (n_polarized * (n_polarized - 1) // 2)


def check_triplet_count(n_weak: int, n_polarized: int, max_triplets: int | None) -> int:
    """The pool's triplet count, or InputError (before any work) when it exceeds ``max_triplets``."""
    count = count_triplets(n_weak, n_polarized)
    if max_triplets is not None and count > max_triplets:
        raise InputError(
            f"the pool makes {count:.3g} triplets ({n_weak} weak × {n_polarized} polarized pairs), more "
            f"than the {max_triplets:.3g} screened at most: narrow the pool with a saved selection "
            f"(--select), or raise --max-triplets (docs/performance.md gives the screening's speed)",
            field="max_triplets",
        )
    return count


def visible_triplet_blocks(
    n_weak: int, n_polarized: int, visible: np.ndarray, block: int
) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """Blocks of (first triplet number, weak, polarized a, polarized b) member indices into ``visible``
    (members × days, weak first) of the triplets observable on a common day; at most ``block`` triplets are
    generated at once, so memory is bounded whatever the pool."""
    bits = np.packbits(visible, axis=1)
    pairs = count_triplets(1, n_polarized)
    total = count_triplets(n_weak, n_polarized)
    for start in range(0, total, block):
        number = np.arange(start, min(start + block, total), dtype=np.int64)
        tw, pair = np.divmod(number, pairs)
        ta, tb = pair_members(pair, n_polarized)
        ta, tb = ta + n_weak, tb + n_weak
        common = np.any(bits[tw] & bits[ta] & bits[tb], axis=1)
        yield start, tw[common], ta[common], tb[common]


@dataclass
class BestTriplets:
    """The ``keep`` triplets of lowest screening total seen so far (ties: the earlier triplet first)."""

    keep: int
    totals: np.ndarray = field(default_factory=lambda: np.empty(0))
    order: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    members: np.ndarray = field(default_factory=lambda: np.empty((3, 0), dtype=np.int64))
    dominant: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=object))

    def merge(self, totals, order, members, dominant) -> None:
        all_totals = np.concatenate([self.totals, totals])
        all_order = np.concatenate([self.order, order])
        chosen = np.lexsort((all_order, all_totals))[: self.keep]
        self.totals, self.order = all_totals[chosen], all_order[chosen]
        self.members = np.concatenate([self.members, members], axis=1)[:, chosen]
        self.dominant = np.concatenate([self.dominant, dominant])[chosen]


def screen_triplets(
    values: np.ndarray, triplets: np.ndarray, template: BudgetInputs
) -> tuple[np.ndarray, np.ndarray]:
    """First-order total RMSE (pp, inf where not finite) and the dominant term of each triplet.

    ``values`` holds (p, p_err, pa, pa_err) per pool member; ``triplets`` is (3, n) member indices.
    """
    n = triplets.shape[1]
    totals, dominant = np.empty(n), np.empty(n, dtype=object)
    for start in range(0, n, SCREEN_CHUNK):
        sl = slice(start, min(start + SCREEN_CHUNK, n))
        idx = triplets[:, sl]
        roll = alignment_roll_deg(values[idx[1], 2], values[idx[2], 2])
        batch = batch_inputs(
            values[idx, 0],
            values[idx, 1],
            values[idx, 2],
            values[idx, 3],
            template=template,
            rolls=tuple(roll + o for o in DEFAULT_ROLL_OFFSETS_DEG),
        )
        with np.errstate(all="ignore"):
            result = screen(batch, idx.shape[1])
        totals[sl] = np.where(np.isfinite(result.total_rmse_pp), result.total_rmse_pp, np.inf)
        dominant[sl] = result.dominant_term
    return totals, dominant


def confirm_triplet(
    template: BudgetInputs, members: tuple[PoolMember, PoolMember, PoolMember], realizations: int, seed: int
):
    """The full Monte Carlo of one triplet at its axis-alignment rolls; (result, cond(X))."""
    weak, first, second = (m.as_calibrator(role) for m, role in zip(members, ROLES, strict=True))
    calibrators = (weak, first, second)
    p = reconstruction_p_frac(calibrators)
    pa = np.array([c.pa_deg for c in calibrators])
    rolls = choose_nominal_roll(
        p, pa, [role == "polarized" for role in ROLES], DEFAULT_ROLL_OFFSETS_DEG, template.mueller
    )
    inputs = replace(template, calibrators=calibrators, rolls_deg=rolls.rolls_deg)
    return run_budget(inputs, realizations, seed), condition_number(
        calibration_matrix(p, pa, rolls.rolls_deg[0])
    )


def suggestion_line(
    members, result, cond: float, screening_total: float | None, common_days: list[str]
) -> dict[str, Any]:
    """One ranked triplet, JSON-ready."""
    dominant = max(result.terms, key=lambda t: t.stats.rmse_pp)
    flagged = [m.name for m in members if set(m.flags) & set(RANKING_FLAGS)]
    return {
        "weak": members[0].name,
        "polarized": [members[1].name, members[2].name],
        "flagged_members": len(flagged),
        "flagged": flagged,
        "bands_measured": int(sum(m.bands_measured for m in members)),
        "total_rmse_pp": result.total.rmse_pp,
        "total_rmse_se_pp": result.total.rmse_se_pp,
        "bias_pp": result.total.bias_pp,
        "median_pp": result.total.median_pp,
        "fraction_beyond_5pp": result.total.fraction_beyond_5pp,
        "screening_rmse_pp": screening_total,
        "dominant_term": dominant.key + (f" ({dominant.star})" if dominant.star else ""),
        "dominant_rmse_pp": dominant.stats.rmse_pp,
        "condition_number": cond,
        "common_visibility": common_days,
    }


#: Triplets whose total is within this many combined Monte Carlo standard errors of the best are tied with it.
TIE_SIGMA = 2.0
#: Flags that count against a member when tied triplets are ranked.
RANKING_FLAGS = ("variable", "poor_fit")


def rank_with_ties(lines: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Lines sorted by total RMSE; those within 2 combined Monte Carlo standard errors of the best are a tie
    (``tied: true``, rank 1), ranked among themselves by fewest flagged members, then most bands measured,
    then the total (the secondary criterion is stated in ``tie_break``)."""
    lines = sorted(lines, key=lambda line: line["total_rmse_pp"])
    if not lines:
        return lines
    best = lines[0]
    for line in lines:
        margin = TIE_SIGMA * float(np.hypot(line["total_rmse_se_pp"], best["total_rmse_se_pp"]))
        line["tied"] = line["total_rmse_pp"] - best["total_rmse_pp"] <= margin
    tied = sorted(
        (line for line in lines if line["tied"]),
        key=lambda line: (line["flagged_members"], -line["bands_measured"], line["total_rmse_pp"]),
    )
    rest = [line for line in lines if not line["tied"]]
    for rank, line in enumerate(tied + rest, start=1):
        line["rank"] = 1 if line["tied"] else rank
        line["tie_break"] = (
            "tied with the best within 2 combined Monte Carlo standard errors: ranked by fewest "
            "flagged members, then most bands measured"
            if line["tied"]
            else None
        )
    return tied + rest


def rank_triplets(
    weak: list[PoolMember],
    polarized: list[PoolMember],
    visible: np.ndarray,
    first: dt.date,
    *,
    template: BudgetInputs,
    confirm: int,
    realizations: int,
    seed: int,
    progress: StageProgress | None = None,
    max_triplets: int = DEFAULT_MAX_TRIPLETS,
) -> dict[str, Any]:
    """Screen every triplet observable on a common day (in blocks: memory bounded whatever the pool),
    confirm the best by Monte Carlo, rank them.  More than ``max_triplets`` is refused before any work.

    ``visible`` is (members × days) for ``weak + polarized`` on the daily grid starting at ``first``.
    """
    clock = time.perf_counter()
    members = weak + polarized
    before = check_triplet_count(len(weak), len(polarized), max_triplets)
    values = np.array([[m.p_pct, m.p_err_pct, m.pa_deg, m.pa_err_deg] for m in members])
    best = BestTriplets(confirm)
    screened = 0
    for start, tw, ta, tb in visible_triplet_blocks(len(weak), len(polarized), visible, SCREEN_CHUNK):
        triplets = np.stack([tw, ta, tb])
        totals, dominant = screen_triplets(values, triplets, template)
        best.merge(totals, start + np.arange(tw.size), triplets, dominant)
        screened += tw.size
        report(progress, "screening", min(start + SCREEN_CHUNK, before), before)
    screening_seconds = time.perf_counter() - clock
    confirmed = []
    for k in range(best.totals.size):
        w, a, b = best.members[:, k]
        chosen = (members[w], members[a], members[b])
        result, cond = confirm_triplet(template, chosen, realizations, seed)
        days = np.flatnonzero(visible[w] & visible[a] & visible[b])
        line = suggestion_line(
            chosen, result, cond, float(best.totals[k]), [day_of(first, d).isoformat() for d in days[[0, -1]]]
        )
        line["screening_dominant_term"] = str(best.dominant[k])
        confirmed.append(line)
        report(progress, "confirming", k + 1, best.totals.size)
    confirmed = rank_with_ties(confirmed)
    return {
        "triplets": screened,
        "triplets_before_visibility": before,
        "confirmed": confirmed,
        "screening_seconds": screening_seconds,
    }
