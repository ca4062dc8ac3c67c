"""``polstd select``: the candidate funnel over the whole catalog, its table, exports and saved selections."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from polstd.catalog.gaia import NEIGHBOUR_RADIUS_ARCSEC
from polstd.catalog.selection import (
    BUILTIN_SELECTIONS,
    NEIGHBOUR_DELTA_G,
    Cut,
    FunnelStep,
    StarColumns,
    apply_cuts,
    criteria,
)
from polstd.criteria import brightness_sample, polarization_class
from polstd.db.records import SelectionInputs
from polstd.errors import ConflictError, InputError, NotFoundError
from polstd.garbage_collection import cyclic_gc_paused
from polstd.polarimetry.variability import object_type_varies


@dataclass
class SelectionResult:
    """The funnel and the candidates (JSON-ready dicts)."""

    cuts: list[Cut]
    funnel: list[FunnelStep]
    candidates: list[dict[str, Any]]
    sample: str
    pol_class: str
    unknown: str = "drop"


def _columns(inputs) -> StarColumns:
    stars = inputs.stars
    n = len(stars)
    index = {s.id: i for i, s in enumerate(stars)}

    def column(name):
        return np.array(
            [np.nan if getattr(s, name) is None else getattr(s, name) for s in stars], dtype=float
        )

    g = column("gaia_g")
    bright = np.zeros(n, dtype=int)
    for neighbour in inputs.neighbours:
        i = index[neighbour.star_id]
        if (
            neighbour.separation_arcsec <= NEIGHBOUR_RADIUS_ARCSEC
            and neighbour.g_mag is not None
            and not np.isnan(g[i])
            and neighbour.g_mag - g[i] < NEIGHBOUR_DELTA_G
        ):
            bright[i] += 1
    references: list[set] = [set() for _ in range(n)]
    for m in inputs.measurements:
        references[index[m.star_id]].add(m.original_reference or f"source {m.source_id}")
    measured = _measured_p(inputs.measurements, index, n)
    predicted = np.array([inputs.band1_predictions.get(s.id, np.nan) for s in stars], dtype=float)
    p = np.where(np.isnan(predicted), measured, predicted)
    origin = np.where(~np.isnan(predicted), "B1 prediction", np.where(np.isnan(measured), "", "measured"))
    return StarColumns(
        star_id=np.array([s.id for s in stars]),
        ecl_lat_deg=column("ecl_lat_deg"),
        gaia_g=g,
        v_mag=column("v_mag"),
        ruwe=column("ruwe"),
        crossmatched=np.array([s.gaia_source_id is not None for s in stars], dtype=bool),
        bright_neighbours=bright,
        independent_measurements=np.array([len(r) for r in references]),
        p_pct=p,
        p_origin=origin,
        measured_p_pct=measured,
        variable=np.array(
            [
                object_type_varies(s.object_type)
                or "variable" in (inputs.current_fit_flags.get(s.id) or "").split(",")
                for s in stars
            ],
            dtype=bool,
        ),
    )


def _measured_p(measurements, index: dict[int, int], n: int) -> np.ndarray:
    """Each star's measured p: the inverse-variance mean of its measurements, the plain mean where none has
    an uncertainty, NaN where none has a p (``np.bincount`` adds in the measurements' order, as a loop over
    them would)."""
    star = np.fromiter((index[m.star_id] for m in measurements), dtype=np.intp, count=len(measurements))
    p = np.array([np.nan if m.p is None else m.p for m in measurements], dtype=float)
    p_err = np.array([np.nan if m.p_err is None else m.p_err for m in measurements], dtype=float)
    has_p = ~np.isnan(p)
    weighted = has_p & (p_err > 0)  # NaN > 0 is False
    variance = p_err[weighted] ** 2
    weight_sum = np.bincount(star[weighted], 1 / variance, minlength=n)
    weighted_p = np.bincount(star[weighted], p[weighted] / variance, minlength=n)
    plain_sum = np.bincount(star[has_p], p[has_p], minlength=n)
    plain_count = np.bincount(star[has_p], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):  # no measurement: NaN, as intended
        plain_mean = np.where(plain_count > 0, plain_sum / plain_count, np.nan)
    return np.where(weight_sum > 0, weighted_p / np.where(weight_sum > 0, weight_sum, 1), plain_mean)


def selection_inputs(uow) -> SelectionInputs:
    """Everything the selection reads, in a few whole-table queries (no IN lists)."""
    band1 = {star_id: bands["1"].p for star_id, bands in uow.fits.band_values(None, ("1",)).items()}
    return SelectionInputs(
        uow.stars.selection_stars(),
        uow.measurements.for_selection(),
        band1,
        uow.stars.neighbours(),
        uow.fits.current_flags(),
    )


def run_selection(
    uow,
    sample: str = "all",
    pol_class: str = "all",
    criteria_file: str | None = None,
    unknown: str = "drop",
) -> SelectionResult:
    """Apply the cuts to every star of the catalog (``unknown``: keep or drop the stars a cut cannot
    decide; a kept candidate lists those cuts in ``unknown_at``)."""
    cuts = criteria(sample, pol_class, criteria_file)
    with cyclic_gc_paused():  # a whole catalog's rows, read and kept until the columns are built
        with uow:
            inputs = selection_inputs(uow)
        columns = _columns(inputs)
    stars = inputs.stars
    mask, funnel, undecided = apply_cuts(columns, cuts, unknown)
    candidates = []
    for i in np.flatnonzero(mask):
        s = stars[i]
        p = columns.p_pct[i]
        candidates.append(
            {
                "star_id": s.id,
                "star": s.name,
                "ra": s.ra_deg,
                "dec": s.dec_deg,
                "ecl_lat": s.ecl_lat_deg,
                "G": s.gaia_g,
                "V": s.v_mag,
                "bp_rp": s.bp_rp,
                "ruwe": s.ruwe,
                "gaia_source_id": s.gaia_source_id,
                "p_pct": None if np.isnan(p) else float(p),
                "p_origin": str(columns.p_origin[i]),
                "independent_measurements": int(columns.independent_measurements[i]),
                "class": polarization_class(None if np.isnan(p) else float(p)),
                "sample": brightness_sample(s.gaia_g),
                "unknown_at": [cut.name for cut, cannot in zip(cuts, undecided[i], strict=True) if cannot],
            }
        )
    return SelectionResult(cuts, funnel, candidates, sample, pol_class, unknown)


def selection_star_ids(uow, name: str | None) -> tuple[list[int], str]:
    """The stars of a selection by name: a saved one, else a built-in sample (:data:`BUILTIN_SELECTIONS`:
    cvz, faint, bright) computed from the catalog as it is, keeping the stars a cut cannot decide (a catalog
    without Gaia data would otherwise have none). Returns the ids and where they come from.

    Parameters
    ----------
    uow
        The unit of work.
    name
        The selection's name; None: every star of the catalog.

    Returns
    -------
    tuple
        The star ids, and a description of the selection for provenance.
    """
    with uow:
        if name is None:
            return uow.stars.all_ids(), "every star of the catalog"
        if uow.selections.exists(name):
            return uow.selections.star_ids(name), f"saved selection {name!r}"
    if name not in BUILTIN_SELECTIONS:
        known = ", ".join(BUILTIN_SELECTIONS)
        raise NotFoundError(
            f"no saved selection called {name!r} (save one with 'polstd select --save NAME'; built in: {known})"
        )
    sample, pol_class = BUILTIN_SELECTIONS[name]
    result = run_selection(uow, sample, pol_class, unknown="keep")
    undecided = sum(1 for c in result.candidates if c["unknown_at"])
    return [c["star_id"] for c in result.candidates], (
        f"built-in selection {name!r} (Mizuki et al. 2026's cuts, sample {sample}; {len(result.candidates)} "
        f"stars, {undecided} of them kept where a cut lacked a value)"
    )


def selection_json(result: SelectionResult) -> dict[str, Any]:
    """``{"funnel": [{"cut", "remaining", "unknown", ...}], "candidates": [...]}``."""
    return {
        "funnel": [asdict(step) for step in result.funnel],
        "unknown": result.unknown,
        "candidates": result.candidates,
        "criteria": [{"name": c.name, **c.options} for c in result.cuts],
    }


#: The candidates' columns with their types and units (the exports and the Python API's QTable).
CANDIDATE_COLUMNS: dict[str, tuple[str, Any]] = {
    "star": ("text", None),
    "ra": ("float", "deg"),
    "dec": ("float", "deg"),
    "ecl_lat": ("float", "deg"),
    "G": ("float", "mag"),
    "V": ("float", "mag"),
    "bp_rp": ("float", "mag"),
    "ruwe": ("float", None),
    "gaia_source_id": ("int", None),
    "p_pct": ("float", "%"),
    "p_origin": ("text", None),
    "independent_measurements": ("int", None),
    "class": ("text", None),
    "sample": ("text", None),
}


def export_candidates(result: SelectionResult, path: str, fmt: str) -> None:
    """The candidates as CSV or ECSV: typed columns (a missing V is masked, not a string) with units."""
    from polstd.io.tables import typed_table

    table = typed_table(
        result.candidates,
        CANDIDATE_COLUMNS,
        qtable=False,
        meta={"criteria": [{"name": c.name, **c.options} for c in result.cuts]},
    )
    from polstd.io.atomic import write_with

    fmt_name = "ascii.ecsv" if fmt == "ecsv" else "ascii.csv"
    write_with(
        path, lambda temporary: table.write(temporary, format=fmt_name, overwrite=True), overwrite=True
    )


def save_selection(uow, name: str, result: SelectionResult) -> int:
    """Store the candidates as a named selection."""
    if not name.strip():
        raise InputError("a selection needs a name", field="save")
    members = [
        {"star_id": c["star_id"], "sample": c["sample"], "pol_class": c["class"]} for c in result.candidates
    ]
    stored_criteria = {
        "cuts": [{"name": c.name, **c.options} for c in result.cuts],
        "sample": result.sample,
        "class": result.pol_class,
    }
    for attempt in (1, 2):  # a concurrent first save of the same name: the second attempt replaces it
        try:
            with uow.writes():
                selection_id = uow.selections.save(name.strip(), stored_criteria, members)
                uow.commit()
            return selection_id
        except ConflictError:
            if attempt == 2:
                raise
    raise AssertionError("unreachable")
