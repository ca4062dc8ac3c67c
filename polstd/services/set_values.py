"""Calibrator sets resolved in the catalog: each member's value in a band, in a value mode, with provenance.

The value modes are those of :mod:`polstd.budget.calibrator_values`: the built-in sets default to
``published`` (a new night never changes the paper's values behind the user's back), user sets to
``current``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from polstd.budget.calibrator_values import (
    MemberChange,
    MemberValue,
    SetValues,
    ValueMode,
    ValueOrigin,
    member_changes,
    parse_value_mode,
)
from polstd.budget.inputs import Calibrator
from polstd.db.records import CalibratorSetRecord, FitRecord, MemberRecord
from polstd.errors import InputError, PolstdError
from polstd.polarimetry.fit_inputs import MODEL_STATUSES
from polstd.polarimetry.passbands import CGI_BANDS, cgi_band


def default_mode(calibrator_set: CalibratorSetRecord) -> str:
    """``published`` for the built-in sets, ``current`` for the others."""
    return "published" if calibrator_set.builtin else "current"


def origin_of(fit: FitRecord) -> ValueOrigin:
    """The provenance of a value taken from ``fit``."""
    if fit.method == "published":
        return ValueOrigin("published", fit_id=fit.id, source=fit.source_name, status=fit.status)
    used = fit.provenance or {}
    return ValueOrigin(
        "fit",
        fit_id=fit.id,
        status=fit.status,
        flags=tuple(fit.flag_list),
        measurements=tuple(used.get("measurements", [])),
        sources=tuple(used.get("sources", [])),
        constants_versions=tuple(used.get("constants_versions", [])),
        code_version=fit.code_version,
    )


def _usable(fit: FitRecord, band: str) -> bool:
    return fit.prediction(band) is not None and (fit.method == "published" or fit.status in MODEL_STATUSES)


def _newest(fits: list[FitRecord], band: str, keep) -> FitRecord | None:
    candidates = [f for f in fits if _usable(f, band) and keep(f)]
    return max(candidates, key=lambda f: (f.created_at is not None, f.id)) if candidates else None


def choose_fit(fits: list[FitRecord], band: str, mode: ValueMode, position: int) -> FitRecord | None:
    """The fit (or published prediction) a member's value comes from in ``mode`` (``fits``: all of the star's)."""
    if mode.kind == "published":
        return _newest(fits, band, lambda f: f.method == "published")
    if mode.kind == "current":
        current = next((f for f in fits if f.is_current and _usable(f, band)), None)
        return current or _newest(fits, band, lambda f: f.method == "published")
    if mode.member_fit_ids is not None:
        wanted = mode.member_fit_ids[position - 1]
        return next((f for f in fits if f.id == wanted and _usable(f, band)), None)
    return _newest(fits, band, lambda f: f.id <= mode.snapshot_id)


def _member_value(
    member: MemberRecord, fits: list[FitRecord], band: str, mode: ValueMode
) -> MemberValue | None:
    if member.star_id is None:
        return MemberValue(reference_calibrator(member), "fixed reference value", ValueOrigin("reference"))
    fit = choose_fit(fits, band, mode, member.position)
    prediction = None if fit is None else fit.prediction(band)
    if fit is None or prediction is None:
        return None
    origin = origin_of(fit)
    return MemberValue(
        Calibrator(
            member.name, member.role, prediction.p, prediction.p_err, prediction.pa, prediction.pa_err
        ),
        origin.describe(),
        origin,
    )


def reference_calibrator(member: MemberRecord) -> Calibrator:
    """The fixed values of a member that is not a catalog star (a reference set's)."""
    values = (member.p_pct, member.p_err_pct, member.pa_deg, member.pa_err_deg)
    if any(v is None for v in values):
        raise InputError(
            f"member {member.position} ({member.name}) has neither a star nor values", field="set_name"
        )
    p, p_err, pa, pa_err = (float(v) for v in values if v is not None)
    return Calibrator(member.name, member.role, p, p_err, pa, pa_err)


#: What a band needs besides the calibrators' values (the built-in optical-model matrix covers Bands 1, 4).
MUELLER_NOTE = (
    "and the instrument's Mueller matrix for the band (--mueller FILE; the built-in model: Bands 1, 4)"
)


def _bands_with_values(calibrator_set, fits, mode: ValueMode) -> list[str]:
    return [
        b
        for b in ("1", "2", "3", "4")
        if all(
            _member_value(m, fits.get(m.star_id, []) if m.star_id is not None else [], b, mode) is not None
            for m in calibrator_set.members
        )
    ]


def _missing(
    member: MemberRecord, set_name: str, band: str, mode: ValueMode, *, has: list[str], measured: bool
) -> InputError:
    """Which member lacks a value, which bands the set has values in, and what the band needs."""
    bands = (
        f"set {set_name} has {mode} values in Band{'s' if len(has) != 1 else ''} {', '.join(has)}; "
        if has
        else ""
    )
    if mode.kind == "published":
        return InputError(
            f"calibrator {member.star_name} of set {set_name} has no published value in Band {band} ({bands}"
            f"Band {band} needs current values: Serkowski fits of the members' measurements, "
            f"{MUELLER_NOTE})",
            field="values",
        )
    if mode.kind == "fit":
        return InputError(
            f"calibrator {member.star_name} of set {set_name} has no fit in Band {band} for {mode}",
            field="values",
        )
    first = (
        f"fit it first ('polstd fit {member.star_name}')"
        if measured
        else f"it has no measurements to fit: ingest its polarimetry (a HONIR night, 'polstd ingest measurements'), "
        f"then 'polstd fit {member.star_name}'"
    )
    return InputError(
        f"calibrator {member.star_name} of set {set_name} has no prediction in Band {band} ({bands}{first}, "
        f"{MUELLER_NOTE}; or choose another band)",
        field="band",
    )


def _fits_of(uow, calibrator_set: CalibratorSetRecord) -> dict[int, list[FitRecord]]:
    ids = [m.star_id for m in calibrator_set.members if m.star_id is not None]
    return {star_id: uow.fits.history(star_id) for star_id in ids}


def values_in_band(
    uow, calibrator_set: CalibratorSetRecord, band: str, values: str | ValueMode | None = None
) -> SetValues:
    """A set's values in ``band`` in the value mode ``values`` (default: the set's); InputError for a member
    without a value there."""
    mode = parse_value_mode(values, default_mode(calibrator_set))
    fits = _fits_of(uow, calibrator_set)
    members = []
    for m in calibrator_set.members:
        value = _member_value(m, fits.get(m.star_id, []) if m.star_id is not None else [], band, mode)
        if value is None:
            measured = m.star_id is not None and bool(uow.measurements.filters_of([m.star_id]))
            has = _bands_with_values(calibrator_set, fits, mode)
            raise _missing(m, calibrator_set.name, band, mode, has=has, measured=measured)
        members.append(value)
    return SetValues(
        calibrator_set.name,
        calibrator_set.scenario,
        band,
        calibrator_set.description,
        calibrator_set.calibrator_noise_pct,
        calibrator_set.dither,
        tuple(members),
        mode,
    )


def resolve_set(uow, name: str, band: int | str, values: str | ValueMode | None = None) -> SetValues:
    """A set's calibrator values in ``band`` (NotFoundError for an unknown set; see :func:`values_in_band`)."""
    top_hat = cgi_band(band)
    with uow:
        return values_in_band(uow, uow.sets.get(name), top_hat.name, values)


@dataclass(frozen=True)
class SetSummary:
    """A set with its values in every band where all members have one, and how it moved since its last
    saved budget."""

    name: str
    scenario: str
    builtin: bool
    description: str | None
    calibrator_noise_pct: float | None
    dither: bool
    member_names: tuple[str, ...]
    roles: tuple[str, ...]
    mode: str
    values_by_band: dict[str, tuple[MemberValue, ...] | None]
    changes_since_budget: dict[str, Any] | None = None
    flags: dict[str, list[str]] = field(default_factory=dict)
    #: Its saved budgets run again when a member's fit moves (:mod:`polstd.services.watched_sets`).
    watched: bool = False

    def to_dict(self) -> dict:
        return {
            "set": self.name,
            "scenario": self.scenario,
            "builtin": self.builtin,
            "description": self.description,
            "calibrator_noise_pct": self.calibrator_noise_pct,
            "dither": self.dither,
            "values": self.mode,
            "members": [
                {"name": n, "role": r, "flags": self.flags.get(n, [])}
                for n, r in zip(self.member_names, self.roles, strict=True)
            ],
            "bands": {
                band: None if values is None else [v.to_dict() for v in values]
                for band, values in self.values_by_band.items()
            },
            "changed_since_budget": self.changes_since_budget,
            "watched": self.watched,
        }


def latest_run_changes(uow, calibrator_set: CalibratorSetRecord) -> dict[str, Any] | None:
    """The set's current values against those of its last saved budget (None when it has none)."""
    runs = uow.budget_runs.list(calibrator_set.name)
    if not runs:
        return None
    run = runs[0]
    try:
        now = values_in_band(uow, calibrator_set, run.band, "current")
    except InputError:
        return None
    changes = member_changes(run.config.get("calibrators", []), now.members)
    moved = [c for c in changes if c.stale]
    return {
        "run": run.id,
        "band": int(run.band),
        "changed": bool(moved),
        "members": [c.to_dict() for c in changes],
        "summary": "; ".join(c.describe() for c in moved),
    }


def run_staleness(uow, run) -> list[MemberChange]:
    """How each member of a saved run's set moved since, in the run's value mode (empty when the set is gone)."""
    try:
        calibrator_set = uow.sets.get(run.set_name)
        mode = run.config.get("values") or ("published" if calibrator_set.builtin else "current")
        now = values_in_band(uow, calibrator_set, run.band, mode)
    except PolstdError:
        return []
    return member_changes(run.config.get("calibrators", []), now.members)


def _flags(uow, calibrator_set: CalibratorSetRecord) -> dict[str, list[str]]:
    ids = [m.star_id for m in calibrator_set.members if m.star_id is not None]
    current = uow.fits.current(ids)
    return {
        m.name: current[m.star_id].flag_list
        for m in calibrator_set.members
        if m.star_id is not None and m.star_id in current
    }


def summarize(uow, calibrator_set: CalibratorSetRecord, values: str | None = None) -> SetSummary:
    """A set with its values in each CGI band (None where a member lacks one) in the value mode ``values``."""
    mode = parse_value_mode(values, default_mode(calibrator_set))
    fits = _fits_of(uow, calibrator_set)
    by_band: dict[str, tuple[MemberValue, ...] | None] = {}
    for band in CGI_BANDS:
        found = [
            _member_value(m, fits.get(m.star_id, []) if m.star_id is not None else [], band, mode)
            for m in calibrator_set.members
        ]
        by_band[band] = (
            tuple(v for v in found if v is not None) if all(v is not None for v in found) else None
        )
    return SetSummary(
        calibrator_set.name,
        calibrator_set.scenario,
        calibrator_set.builtin,
        calibrator_set.description,
        calibrator_set.calibrator_noise_pct,
        calibrator_set.dither,
        tuple(m.name for m in calibrator_set.members),
        tuple(m.role for m in calibrator_set.members),
        str(mode),
        by_band,
        latest_run_changes(uow, calibrator_set),
        _flags(uow, calibrator_set),
        calibrator_set.watched,
    )


def summarize_sets(uow, values: str | None = None) -> list[SetSummary]:
    """Every set with its values in each CGI band."""
    with uow:
        return [summarize(uow, s, values) for s in uow.sets.list()]
