"""The refit use case: every ingest path refits the stars it touched through :func:`refit_in`.

Each refit adds a fit row per star (history kept).  A fit that produced a
model (status ok or lambda_max_fixed) becomes the star's current fit; a
failed or underdetermined refit is recorded but leaves the current fit (and
so the calibrator values) as they were.  Percent and degrees throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, NamedTuple

from polstd.cached_attribute import cached_attribute
from polstd.db.records import BandValue, FitRecord
from polstd.errors import InputError
from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.fit_inputs import FitInput, FitMeasurement
from polstd.polarimetry.spectra import estimate_teff
from polstd.polarimetry.star_fits import FitSettings, PrecomputedFits, StarFit, fit_dict, fit_stars
from polstd.polarimetry.variability import object_type_varies
from polstd.progress import StageProgress
from polstd.services.watched_sets import moved_stars, queue_watched_budgets

if TYPE_CHECKING:
    from polstd.services.star_assignment import AssignmentPlan

SUMMARY_BANDS = ("1", "4")
#: The star attributes a fit reads, in the order of ``uow.fits.star_inputs`` (after the name).
FIT_ATTRIBUTES = ("bp_rp", "spectral_type", "object_type")


@dataclass(frozen=True)
class PredictionState:
    """A band prediction as the set values see it (percent, degrees)."""

    p: float
    p_err: float
    pa: float
    pa_err: float
    origin: str


@dataclass(frozen=True)
class PredictionChange:
    """How one band's prediction moved; ``flagged`` when by more than 1σ (of the previous value)."""

    band: str
    before: PredictionState | None
    after: PredictionState | None

    @property
    def flagged(self) -> bool:
        if self.before is None or self.after is None:
            return False
        dpa = abs((self.after.pa - self.before.pa + 90.0) % 180.0 - 90.0)
        return abs(self.after.p - self.before.p) > self.before.p_err or dpa > self.before.pa_err

    def to_dict(self) -> dict[str, Any]:
        return {
            "before": None if self.before is None else self.before.__dict__,
            "after": None if self.after is None else self.after.__dict__,
            "flagged": self.flagged,
        }


@dataclass
class RefitSummary:
    """The outcome of refitting one star: its status, and (made when first asked: a catalog ingest refits
    tens of thousands of stars and reports only their statuses) the stored fit as JSON and how its Band 1
    and 4 predictions moved."""

    star: str
    fit_id: int
    stored: StarFit = field(repr=False)
    #: The star's stored values before the refit, by band.
    values_before: dict[str, BandValue] = field(repr=False, compare=False)

    @property
    def status(self) -> str:
        return self.stored.values["status"]

    @property
    def reason(self) -> str:
        return self.stored.reason

    @property
    def became_current(self) -> bool:
        return self.stored.has_model

    @cached_attribute
    def previous(self) -> dict[str, PredictionState | None]:
        """The star's predictions before the refit, by band."""
        return {band: _state(self.values_before.get(band)) for band in SUMMARY_BANDS}

    @cached_attribute
    def fit(self) -> dict[str, Any]:
        return fit_dict(
            self.stored.values, self.stored.predictions, self.star, self.fit_id, self.stored.has_model
        )

    @cached_attribute
    def changes(self) -> list[PredictionChange]:
        after = self.previous
        if self.stored.has_model:
            new = {p["band"]: p for p in self.stored.predictions}
            after = {
                band: PredictionState(
                    new[band]["p"],
                    new[band]["p_err"],
                    new[band]["pa"],
                    new[band]["pa_err"],
                    f"serkowski fit #{self.fit_id}",
                )
                for band in SUMMARY_BANDS
            }
        return [PredictionChange(band, self.previous[band], after[band]) for band in SUMMARY_BANDS]

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.fit,
            "became_current": self.became_current,
            "changes": {c.band: c.to_dict() for c in self.changes},
        }


def _state(value: BandValue | None) -> PredictionState | None:
    if value is None:
        return None
    origin = "published" if value.method == "published" else f"{value.method} fit #{value.fit_id}"
    return PredictionState(value.p, value.p_err, value.pa, value.pa_err, origin)


def fit_record_dict(fit: FitRecord | None, star_name: str) -> dict[str, Any] | None:
    """The JSON form of a stored fit."""
    if fit is None:
        return None
    values = vars(fit)  # fit_dict reads the columns it shows by name
    predictions = [p.__dict__ for p in fit.predictions]
    return fit_dict(values, predictions, star_name, fit.id, fit.is_current)


def refit_in(
    uow,
    star_ids,
    settings: FitSettings = FitSettings(),
    factory: DesignFactory | None = None,
    progress: StageProgress | None = None,
    *,
    precomputed: PrecomputedFits | None = None,
) -> list[RefitSummary]:
    """Fit the Serkowski law to each star's measurements and store the fits and CGI-band predictions, in the
    caller's open unit of work (bulk reads and inserts; large batches fitted on every core).  A star whose
    inputs are those of a fit in ``precomputed`` (computed before the write transaction) takes that fit."""
    from polstd.budget.report import code_version

    inputs = refit_inputs(uow, star_ids)
    fitted = fit_stars(inputs.stars, settings, code_version(), factory, progress, precomputed=precomputed)
    return store_refits(uow, inputs, fitted)


class RefitInputs(NamedTuple):
    """What a refit reads in its write transaction: each star's fit inputs, and its band values before."""

    stars: list[FitInput]
    before: dict[int, dict[str, BandValue]]


def refit_inputs(uow, star_ids) -> RefitInputs:
    """:func:`refit_in`'s first step: lock the stars (PostgreSQL), then read their inputs and values."""
    star_ids = sorted({int(i) for i in star_ids})
    uow.stars.lock_for_refit(star_ids)  # then read: what a concurrent refit of these stars committed is seen
    inputs = uow.measurements.fit_inputs(uow.fits.star_inputs(star_ids))
    return RefitInputs(inputs, uow.fits.band_values(star_ids, SUMMARY_BANDS))


def store_refits(uow, inputs: RefitInputs, fitted: list[StarFit]) -> list[RefitSummary]:
    """:func:`refit_in`'s last step: store the fits of ``inputs``' stars (``fitted``, in their order)."""
    fit_ids = uow.fits.insert([f.values for f in fitted], [f.predictions for f in fitted])
    return [
        RefitSummary(star=star.name, fit_id=fit_id, stored=fit, values_before=inputs.before[star.star_id])
        for star, fit, fit_id in zip(inputs.stars, fitted, fit_ids, strict=True)
    ]


def refit_stars(
    uow,
    names: list[str] | None = None,
    *,
    all_stars: bool = False,
    settings: FitSettings = FitSettings(),
    progress: StageProgress | None = None,
    executor=None,
    by: str | None = None,
) -> list[RefitSummary]:
    """``polstd fit``: refit the named stars (or all) in one transaction (the fits on ``executor``'s cluster
    when given: :mod:`polstd.execution`), then queue the budgets of the watched sets whose members' fits
    moved (``by``: who asked).  The fits are computed first, from
    a read of the catalog, and written by a short writer that re-reads the inputs (a star changed in
    between by another writer is fitted again there): other writers are not kept waiting by the fits."""
    if not (all_stars or names):
        raise InputError("name one or more stars, or give --all", field="stars")
    with uow:
        ahead = precompute_fits(
            uow, _star_ids(uow, names, all_stars), settings, progress=progress, executor=executor
        )
    with uow.writes():
        summaries = refit_in(uow, _star_ids(uow, names, all_stars), settings, precomputed=ahead)
        uow.commit()
    queue_watched_budgets(uow, moved_stars(summaries), by=by)
    return summaries


def _star_ids(uow, names: list[str] | None, all_stars: bool) -> list[int]:
    return uow.stars.all_ids() if all_stars else [uow.stars.get(name).id for name in names or []]


def precompute_fits(
    uow,
    star_ids,
    settings: FitSettings = FitSettings(),
    factory: DesignFactory | None = None,
    progress: StageProgress | None = None,
    *,
    extra: dict[int, list] | None = None,
    executor=None,
) -> PrecomputedFits:
    """The fits of the stars as the catalog holds them now (read in the caller's unit of work), for
    :func:`refit_in` to take inside a later write transaction.  ``extra`` adds measurements that a writer is
    about to store (star id → :class:`FitMeasurement` list, after the stored ones)."""
    from polstd.budget.report import code_version

    inputs = uow.measurements.fit_inputs(uow.fits.star_inputs(star_ids))
    return PrecomputedFits.of(
        with_measurements(inputs, extra or {}), settings, code_version(), factory, progress
    )


class ReadAhead(NamedTuple):
    """What an ingest works out before its write transaction: where its records go (an
    :class:`~polstd.services.star_assignment.AssignmentPlan`, kept if the catalog is unchanged when it
    writes) and the fits of the stars they touch."""

    plan: AssignmentPlan
    fits: PrecomputedFits


def precompute_planned_fits(
    uow,
    plan,
    measurements: dict[int, list[FitMeasurement]],
    *,
    settings: FitSettings = FitSettings(),
    factory: DesignFactory | None = None,
    progress: StageProgress | None = None,
    replaced_source: str | None = None,
) -> PrecomputedFits:
    """The fits an ingest will need, computed before its write transaction: ``plan`` (an
    :class:`~polstd.services.star_assignment.AssignmentPlan`) says which stars the records go to, and
    ``measurements`` what each star gains (keyed by :meth:`AssignmentPlan.targets`: negative for a new
    star).  Existing stars get the attributes the ingest will fill in; ``replaced_source``'s measurements,
    which the ingest replaces, are left out."""
    from polstd.budget.report import code_version

    stars = uow.fits.star_inputs(sorted(t for t in measurements if t >= 0))
    fills = plan.filled_attributes()
    for star_id, (name, *attributes) in stars.items():
        fill = fills.get(star_id, {})
        stars[star_id] = (
            name,
            *(
                value if value is not None else fill.get(key)
                for key, value in zip(FIT_ATTRIBUTES, attributes, strict=True)
            ),
        )
    inputs = uow.measurements.fit_inputs(stars)
    if replaced_source is not None:  # the ingest replaces that source's measurements
        inputs = [
            replace(star, measurements=tuple(m for m in star.measurements if m.source != replaced_source))
            for star in inputs
        ]
    for k, row in enumerate(plan.new_rows):
        if -(k + 1) in measurements:
            inputs.append(
                FitInput(
                    -(k + 1),
                    row["name"],
                    bp_rp=row.get("bp_rp"),
                    spectral_type=row.get("spectral_type"),
                    object_type=row.get("object_type"),
                )
            )
    return PrecomputedFits.of(
        with_measurements(inputs, measurements), settings, code_version(), factory, progress
    )


def with_measurements(inputs: list[FitInput], extra: dict[int, list]) -> list[FitInput]:
    """The inputs with measurements appended (star id → measurements), as the database will return them
    once they are stored (in id order: after the stored ones)."""
    return [
        replace(star, measurements=star.measurements + tuple(extra[star.star_id]))
        if star.star_id in extra
        else star
        for star in inputs
    ]


def fit_input_signature(star) -> tuple[str, bool]:
    """What a refit takes from a star besides its measurements: where its Teff comes from, and whether its
    object type varies (a star record with bp_rp, spectral_type and object_type)."""
    return estimate_teff(star.bp_rp, star.spectral_type).method, object_type_varies(star.object_type)


def refit_if_inputs_changed(uow, before: dict[int, tuple[str, bool]], star_ids) -> list[RefitSummary]:
    """Refit, in the open unit of work, the measured stars among ``star_ids`` whose
    :func:`fit_input_signature` is no longer ``before``'s; returns their refits."""
    after = {s.id: fit_input_signature(s) for s in uow.stars.by_ids(star_ids)}
    changed = [i for i, signature in after.items() if signature != before.get(i)]
    measured = sorted(uow.measurements.filters_of(changed)) if changed else []
    return refit_in(uow, measured) if measured else []
