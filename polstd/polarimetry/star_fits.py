"""Serkowski fits of many stars and their CGI-band predictions (pure: no database).

:func:`fit_stars` turns :class:`FitInput` objects (a star's colour, spectral
type and measurements) into :class:`StarFit` objects: the fit's column values
and its Band 1-4 predictions, ready to store.  Large batches are fitted on
every core.  Measurements without a positive uncertainty cannot be weighted
(catalog rows with σp = 0 or missing) and are skipped.  Percent, degrees, nm.
"""

from __future__ import annotations

import functools
import json
import math
import multiprocessing
import os
import sys
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from polstd.errors import InputError
from polstd.execution import die_with_parent
from polstd.garbage_collection import cyclic_gc_paused
from polstd.json_text import JSONText, decoded
from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.batched_predictions import predict_many
from polstd.polarimetry.fit_inputs import FitInput, FitMeasurement, FitSettings
from polstd.polarimetry.multi_band_fits import fit_multi_band_stars
from polstd.polarimetry.passbands import CGI_BANDS, FilterLibrary
from polstd.polarimetry.serkowski import (
    BandDesign,
    BandPredictionValue,
    SerkowskiResult,
    StarData,
    fit_serkowski,
    predict_band_polarization,
    validate_k_mode,
)
from polstd.polarimetry.single_band_fits import OneBandStars, fit_one_band_stars
from polstd.polarimetry.spectra import KuruczGrid, estimate_teff
from polstd.polarimetry.variability import EpochMeasurement, epoch_tests, object_type_varies
from polstd.progress import StageProgress, report

#: Batches of at least this much work are fitted in worker processes, one per core; below it the workers'
#: start-up (imports, design factories, about 3.5 s) and the pickling of inputs and fits cost more than they
#: save.  Work: a star measured in one band counts ONE_BAND_WORK, a star measured at two or more
#: wavelengths one (both are fitted in batches: about 0.13 and 0.25 ms a star in one process).  Measured
#: on the Panopoulou-sized catalog (40,482 stars, 13,260 of them multi-band: 0.6 of this threshold): 24.6 s
#: in one process, 26.2 s on two workers.
PARALLEL_MIN_WORK = 45_000
ONE_BAND_WORK = 0.5


@dataclass(frozen=True)
class StarFit:
    """A fit ready to store: its column values, its predictions, and whether it has a model."""

    star_id: int
    values: dict[str, Any]
    predictions: list[dict[str, Any]] = field(default_factory=list)

    @property
    def has_model(self) -> bool:
        return bool(self.values.get("is_current"))

    @property
    def reason(self) -> str:
        return self.values.get("reason") or ""


def make_design_factory(spectra_dir: str | None = None) -> DesignFactory:
    """Filters from pyphot and the Kurucz grid if one is found (else blackbodies)."""
    return DesignFactory(FilterLibrary(), KuruczGrid.locate(spectra_dir))


def _finite_or_none(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _usable(star: FitInput) -> list[tuple[FitMeasurement, tuple[float, float, float]]]:
    """The measurements a fit can weight (a positive uncertainty) with their (q, u, σ)."""
    return list(star.usable)


def fit_one(star: FitInput, k_mode: str, factory: DesignFactory):
    """Fit one star; returns (result, teff estimate, spectrum label, CGI predictions)."""
    teff = estimate_teff(star.bp_rp, star.spectral_type)
    spectrum = f"{factory.spectrum_label(teff.teff_k)}; Teff from {teff.method}"
    usable = _usable(star)
    if star.measurements and not usable:
        return (
            SerkowskiResult(
                "underdetermined",
                f"none of the {len(star.measurements)} measurement(s) has an uncertainty",
                k_mode,
                0,
            ),
            teff,
            spectrum,
            [],
        )
    try:
        designs = [factory.design(teff.teff_k, m.filter_name, m.wavelength_nm) for m, _ in usable]
        values = np.array([v for _, v in usable], dtype=float).reshape(-1, 3)
        result = fit_serkowski(StarData(designs, values[:, 0], values[:, 1], values[:, 2]), k_mode)
        predictions = (
            [predict_band_polarization(result, d, b) for b, d in factory.cgi_designs(teff.teff_k).items()]
            if result.has_model
            else []
        )
    except InputError as exc:
        result, predictions = SerkowskiResult("failed", str(exc), k_mode, len(usable)), []
    return result, teff, spectrum, predictions


def variability(star: FitInput) -> tuple[list, str | None]:
    """The across-epoch tests of a star's filters, and why it is flagged variable (None when it is not)."""
    usable = _usable(star)
    filters = [m.filter_name for m, _ in usable]
    # A filter measured once has nothing to compare (most catalog stars: every filter).
    tests = (
        epoch_tests(
            [EpochMeasurement(m.filter_name, v[0], v[1], v[2], m.epoch, m.reference) for m, v in usable]
        )
        if len(set(filters)) < len(filters)
        else []
    )
    reasons = [
        f"{t.filter_name}: {t.epochs} epochs inconsistent (χ² {t.chi2:.1f} for {t.dof} dof)"
        for t in tests
        if t.variable
    ]
    if object_type_varies(star.object_type):
        reasons.append(f"object type {star.object_type}")
    return tests, "; ".join(reasons) or None


def provenance(star: FitInput, result: SerkowskiResult, tests: list, variable_reason: str | None) -> dict:
    """What a fit was made from: its measurements, their sources and constants versions, and the priors."""
    used = [m for m, _ in _usable(star)]
    return {
        "measurements": sorted(m.id for m in used if m.id is not None),
        "sources": sorted({m.source for m in used if m.source}),
        "constants_versions": sorted({m.constants_version for m in used if m.constants_version}),
        "priors": [
            {"parameter": name, "centre": centre, "sigma": sigma} for name, centre, sigma in result.priors
        ],
        "variability": [t.to_dict() for t in tests],
        "variable": variable_reason,
    }


def _with_excess(prediction_rows: list[dict], excess_pct: float) -> list[dict]:
    """The predictions' σp grown (in quadrature) by a variable star's excess scatter."""
    if excess_pct <= 0:
        return prediction_rows
    return [
        {
            **row,
            "p_err": float(np.hypot(row["p_err"], excess_pct)),
            "p_err_cov": float(np.hypot(row["p_err_cov"], excess_pct)),
        }
        for row in prediction_rows
    ]


def fit_values(star: FitInput, k_mode: str, factory: DesignFactory, code_version: str) -> StarFit:
    """The fit of one star as stored values (no database)."""
    result, teff, spectrum, predictions = fit_one(star, k_mode, factory)
    return star_fit(star, result, teff, spectrum, predictions, code_version=code_version)


def fit_values_many(
    stars: list[FitInput], k_mode: str, factory: DesignFactory, code_version: str
) -> list[StarFit]:
    """The fits of many stars as stored values: the stars measured in one band shape all at once
    (:mod:`polstd.polarimetry.single_band_fits`), those measured at several wavelengths all at once too
    (:mod:`polstd.polarimetry.multi_band_fits`), their predictions all at once
    (:func:`~polstd.polarimetry.batched_predictions.predict_many`), and any other star one by one.  The
    cyclic collector is paused meanwhile: the block's inputs, designs and results live until its end, and
    its scans of them made the fits of 40,000 stars in blocks of 5,000 take 7.3-10.3 s instead of 5.8 s."""
    with cyclic_gc_paused():
        return _fit_values_many(stars, k_mode, factory, code_version)


def _fit_values_many(
    stars: list[FitInput], k_mode: str, factory: DesignFactory, code_version: str
) -> list[StarFit]:
    one_band: list[tuple[int, OneBandInputs]] = []
    multi_band: list[tuple[int, MultiBandInputs]] = []
    for i, star in enumerate(stars):
        prepared = _batched_inputs(star, factory)
        if isinstance(prepared, OneBandInputs):
            one_band.append((i, prepared))
        elif prepared is not None:
            multi_band.append((i, prepared))
    fitted = _fit_one_band(one_band, k_mode) + _fit_multi_band(multi_band, k_mode)
    fits: list[StarFit | None] = [None] * len(stars)
    for (i, result, prepared), predictions in zip(fitted, _predictions(fitted), strict=True):
        fits[i] = star_fit(
            stars[i], result, prepared.teff, prepared.spectrum, predictions, code_version=code_version
        )
    return [
        fit if fit is not None else fit_values(star, k_mode, factory, code_version)
        for star, fit in zip(stars, fits, strict=True)
    ]


def _fit_one_band(
    one_band: list[tuple[int, OneBandInputs]], k_mode: str
) -> list[tuple[int, SerkowskiResult, Any]]:
    if not one_band:
        return []
    inputs = [p for _, p in one_band]
    values = np.array([v for p in inputs for v in p.values], dtype=float).reshape(-1, 3)
    data = OneBandStars(
        [p.design for p in inputs],
        np.repeat(np.arange(len(inputs)), [len(p.values) for p in inputs]),
        values[:, 0],
        values[:, 1],
        values[:, 2],
    )
    results = fit_one_band_stars(data, k_mode)
    return [(i, result, p) for (i, p), result in zip(one_band, results, strict=True)]


def _fit_multi_band(
    multi_band: list[tuple[int, MultiBandInputs]], k_mode: str
) -> list[tuple[int, SerkowskiResult, Any]]:
    """The fits the batch settles (the others are left out: fitted one by one)."""
    if not multi_band:
        return []
    results = fit_multi_band_stars([p.data for _, p in multi_band], k_mode)
    return [(i, result, p) for (i, p), result in zip(multi_band, results, strict=True) if result is not None]


def _predictions(fitted: list[tuple[int, SerkowskiResult, Any]]) -> list[list[BandPredictionValue]]:
    """Each fit's CGI-band predictions (none without a model), band by band over all the fits at once."""
    modelled = [k for k, (_, result, _) in enumerate(fitted) if result.has_model]
    by_band = {
        band: predict_many(
            [fitted[k][1] for k in modelled], [fitted[k][2].cgi_designs[band] for k in modelled], band
        )
        for band in CGI_BANDS
    }
    out: list[list[BandPredictionValue]] = [[] for _ in fitted]
    for j, k in enumerate(modelled):
        out[k] = [by_band[band][j] for band in CGI_BANDS]
    return out


@dataclass(frozen=True)
class MultiBandInputs:
    """What the fit of a star measured at several wavelengths needs: its Teff estimate, spectrum label,
    measurements with their designs, and the designs of the CGI bands it is predicted in."""

    teff: Any
    spectrum: str
    data: StarData
    cgi_designs: dict[str, BandDesign]


@dataclass(frozen=True)
class OneBandInputs:
    """What the fit of a one-band star needs: its Teff estimate, spectrum label, design and (q, u, σ), and
    the designs of the CGI bands it is predicted in."""

    teff: Any
    spectrum: str
    design: BandDesign
    values: list[tuple[float, float, float]]
    cgi_designs: dict[str, BandDesign]


def _batched_inputs(star: FitInput, factory: DesignFactory) -> OneBandInputs | MultiBandInputs | None:
    """The inputs of a star the batched fits take: its usable measurements all finite with σ > 0, in one
    band shape (one filter, or one wavelength) or several; None for any other star, or when a design cannot
    be made (fitted one by one, which reports what is wrong).  Plain floats: numpy's per-call cost on a
    star's few values was most of this step (the factory keeps the spectra and designs of each Teff)."""
    usable = _usable(star)
    shapes = {(m.filter_name, m.wavelength_nm if m.filter_name == "mono" else None) for m, _ in usable}
    values = [v for _, v in usable]
    if (
        not shapes
        or not all(math.isfinite(x) for v in values for x in v)
        or not all(v[2] > 0 for v in values)
    ):
        return None
    one_shape = len(shapes) == 1
    try:
        spectrum = factory.star_spectrum(star.bp_rp, star.spectral_type)
        designs = [
            factory.design(spectrum.teff.teff_k, m.filter_name, m.wavelength_nm)
            for m, _ in (usable[:1] if one_shape else usable)
        ]
    except InputError:
        return None
    if one_shape:
        return OneBandInputs(spectrum.teff, spectrum.label, designs[0], values, spectrum.cgi_designs)
    q, u, sigma = (np.array(column, dtype=float) for column in zip(*values, strict=True))
    return MultiBandInputs(
        spectrum.teff, spectrum.label, StarData(designs, q, u, sigma), spectrum.cgi_designs
    )


def star_fit(star: FitInput, result, teff, spectrum: str, predictions, *, code_version: str) -> StarFit:
    """A star's fit (its result, Teff, spectrum and band predictions) as stored values."""
    tests, variable_reason = variability(star)
    flags = list(result.flags) + (["variable"] if variable_reason else [])
    row = {
        "star_id": star.star_id,
        "method": "serkowski",
        "status": result.status,
        "reason": result.reason or None,
        "k_mode": result.k_mode,
        "n_meas": result.n_meas,
        "spectrum": spectrum[:128],
        "teff_k": teff.teff_k,
        "code_version": code_version,
        "is_current": result.has_model,
        "flags": ",".join(flags),
        "provenance": provenance(star, result, tests, variable_reason),
    }
    if result.has_model:
        row.update(
            p_max=result.p_max,
            p_max_err=result.p_max_err,
            lambda_max_nm=result.lambda_max_nm,
            lambda_max_err_nm=result.lambda_max_err_nm if result.lambda_max_free else 0.0,
            k=result.k,
            k_err=result.k_err if result.k_free else 0.0,
            pa=result.pa,
            pa_err=result.pa_err,
            q_max=result.q_max,
            u_max=result.u_max,
            chi2_red=_finite_or_none(result.chi2_red),
            inflation=result.inflation,
            covariance={
                "parameters": ["q_max", "u_max", "lambda_max_nm", "K"],
                "matrix": np.asarray(result.covariance).tolist(),
            },
        )
    prediction_rows = [
        {
            "band": v.band,
            "p": v.p,
            "p_err": v.p_err,
            "p_err_cov": v.p_err_cov,
            "pa": v.pa,
            "pa_err": v.pa_err,
            "q": float(v.q),
            "u": float(v.u),
        }
        for v in predictions
    ]
    excess = max((t.excess_sigma_pct for t in tests if t.variable), default=0.0)
    return StarFit(star.star_id, row, _with_excess(prediction_rows, excess))


def _fit_chunk(task: tuple) -> list[StarFit]:
    """Worker: fit a chunk of stars with a design factory of its own."""
    stars, k_mode, spectra_dir, code_version = task
    return fit_values_many(stars, k_mode, make_design_factory(spectra_dir), code_version)


@dataclass(frozen=True)
class PrecomputedFits:
    """Fits computed ahead (before a write transaction, from the inputs a writer expects), keyed by what each
    was computed from (:meth:`FitInput.content_key`).  A star whose inputs, read again inside the
    transaction, have the same key gets its fit from here; any other is fitted there."""

    k_mode: str
    code_version: str
    fits: dict[tuple, StarFit] = field(default_factory=dict)

    @classmethod
    def of(
        cls,
        stars: list[FitInput],
        settings: FitSettings,
        code_version: str,
        factory: DesignFactory | None = None,
        progress: StageProgress | None = None,
        *,
        executor=None,
    ) -> PrecomputedFits:
        fitted = fit_stars(stars, settings, code_version, factory, progress, executor=executor)
        keys = [star.content_key() for star in stars]
        return cls(validate_k_mode(settings.k_mode), code_version, dict(zip(keys, fitted, strict=True)))

    def fit_for(self, star: FitInput) -> StarFit | None:
        """The fit of ``star`` if it was computed ahead from the same inputs, with the star's own ids."""
        try:
            ahead = self.fits.get(star.content_key())
        except TypeError:  # an unhashable value in the inputs: no match
            return None
        if ahead is None:
            return None
        provenance = dict(ahead.values["provenance"])
        provenance["measurements"] = sorted(m.id for m, _ in _usable(star) if m.id is not None)
        values = {**ahead.values, "star_id": star.star_id, "provenance": provenance}
        return StarFit(star.star_id, values, ahead.predictions)


def fit_stars(
    stars: list[FitInput],
    settings: FitSettings,
    code_version: str,
    factory: DesignFactory | None = None,
    progress: StageProgress | None = None,
    *,
    precomputed: PrecomputedFits | None = None,
    executor=None,
) -> list[StarFit]:
    """Fit every star (in order); large batches on every core, or on ``executor``'s cluster
    (:mod:`polstd.execution`; the same fits).  One bad star never stops the batch.
    ``progress`` is told ("fitting", stars done, stars).  Stars found in ``precomputed`` (same inputs,
    settings and code version) take their fit from it."""
    k_mode = validate_k_mode(settings.k_mode)
    if precomputed is not None and (precomputed.k_mode, precomputed.code_version) == (k_mode, code_version):
        ahead = [precomputed.fit_for(star) for star in stars]
        missing = [star for star, fit in zip(stars, ahead, strict=True) if fit is None]
        fitted = iter(
            fit_stars(missing, settings, code_version, factory, progress, executor=executor)
            if missing
            else []
        )
        return [fit if fit is not None else next(fitted) for fit in ahead]
    if executor is not None and stars:
        return _fit_on_executor(stars, k_mode, settings, code_version, executor=executor, progress=progress)
    workers = os.cpu_count() or 1
    nonlinear = sum(len({(m.filter_name, m.wavelength_nm) for m in s.measurements}) >= 2 for s in stars)
    total = len(stars)
    work = nonlinear + (total - nonlinear) * ONE_BAND_WORK
    if work < PARALLEL_MIN_WORK or workers < 2 or not _workers_can_start():
        return _fit_here(
            stars, k_mode, factory or make_design_factory(settings.spectra_dir), code_version, progress
        )
    try:
        return _fit_on_workers(stars, k_mode, settings, code_version, workers=workers, progress=progress)
    except BrokenProcessPool:
        # The workers could not start: a script run without ``if __name__ == "__main__":`` re-runs itself in
        # each spawned worker.  The same fits, here, one core.
        return _fit_here(
            stars, k_mode, factory or make_design_factory(settings.spectra_dir), code_version, progress
        )


def _workers_can_start() -> bool:
    """Whether spawned workers can start: each one imports the ``__main__`` script, so a script without an
    ``if __name__ == "__main__":`` guard would run itself again in every worker (and wait there for the
    catalog its parent holds).  polstd's own command, an interactive session or a notebook are safe."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if path is None:
        return True
    spec = getattr(main, "__spec__", None)
    if spec is not None and spec.name.split(".")[0] in ("polstd", "polstd_cli"):
        return True
    try:
        with open(path, encoding="utf-8", errors="replace") as script:
            source = script.read(1 << 20)
    except OSError:
        return False
    return "__main__" in source or "polstd_cli" in source  # the guard, or polstd's console-script wrapper


#: Stars fitted together here between two progress reports (the batched fits want blocks of thousands: a
#: block's multi-band stars are iterated together; 2,000 stars take about half a second).
PROGRESS_BLOCK = 2000


def _fit_here(stars, k_mode, factory, code_version, progress) -> list[StarFit]:
    fits: list[StarFit] = []
    total = len(stars)
    for first in range(0, total, PROGRESS_BLOCK):
        fits += fit_values_many(stars[first : first + PROGRESS_BLOCK], k_mode, factory, code_version)
        report(progress, "fitting", len(fits), total)
    return fits


def _fit_process_pool(workers: int) -> ProcessPoolExecutor:
    """Worker processes for fits: spawned ("spawn": a forked child would share the parent's database
    connections), each stopping when this process dies (:func:`~polstd.execution.die_with_parent`)."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=die_with_parent,
        initargs=(os.getpid(),),
    )


def _fit_on_workers(stars, k_mode, settings, code_version, *, workers, progress) -> list[StarFit]:
    chunks = [stars[i :: 4 * workers] for i in range(4 * workers)]
    by_star: dict[int, StarFit] = {}
    with _fit_process_pool(workers) as pool:
        tasks = [
            pool.submit(_fit_chunk, (chunk, k_mode, settings.spectra_dir, code_version)) for chunk in chunks
        ]
        for task in as_completed(tasks):
            by_star.update((fit.star_id, fit) for fit in task.result())
            report(progress, "fitting", len(by_star), len(stars))
    return [by_star[star.star_id] for star in stars]


class BackgroundFits:
    """Blocks of stars fitted in one worker process while the caller works on (reads the next block, stores
    the one before): a streamed ingest's refits use both cores.  The process is started when this is made
    (its imports, about 3.5 s, overlap whatever the caller does first) and dies with its parent; it keeps
    one design factory for all its blocks.  The fits are :func:`fit_values_many`'s, bit for bit.

    Used as a context manager; :meth:`submit` returns a future of the block's fits.  Raises
    :class:`~concurrent.futures.process.BrokenProcessPool` from the future when the worker could not run
    (the caller then fits the block itself)."""

    def __init__(self, settings: FitSettings, code_version: str):
        self._k_mode, self._spectra_dir = validate_k_mode(settings.k_mode), settings.spectra_dir
        self._code_version = code_version
        self._pool = _fit_process_pool(1)
        self._started = self._pool.submit(_background_factory, settings.spectra_dir)  # start it now

    @staticmethod
    def worthwhile(stars_expected: int) -> bool:
        """Whether fitting up to ``stars_expected`` stars in the background can save time: two cores, a
        worker that can start, and enough stars to repay its start-up."""
        return (os.cpu_count() or 1) >= 2 and stars_expected >= BACKGROUND_MIN_STARS and _workers_can_start()

    def submit(self, stars: list[FitInput]) -> PendingFits:
        return PendingFits(
            self._pool.submit(
                _fit_in_background, _packed_inputs(stars), self._k_mode, self._spectra_dir, self._code_version
            )
        )

    def ready(self) -> bool:
        """Whether the worker has started (its imports done): work sent now is taken at once."""
        return self._started.done()

    def call_with_library(self, function, *args) -> Future:
        """A future of ``function(*args, library)`` run in the worker, ``library`` its filter library
        (``function`` crosses by its name: a module-level function)."""
        return self._pool.submit(_with_library, function, self._spectra_dir, args)

    def __enter__(self) -> BackgroundFits:
        return self

    def __exit__(self, *exc) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


#: Stars a streamed ingest must refit for :class:`BackgroundFits` to be worth its worker's start-up.
BACKGROUND_MIN_STARS = 20_000


@functools.cache
def _background_factory(spectra_dir: str | None) -> DesignFactory:
    """In the worker process only: its one design factory, kept across blocks (a new factory per block
    computes every design again: a fifth of a block's time)."""
    return make_design_factory(spectra_dir)


def _with_library(function, spectra_dir: str | None, args: tuple):
    with cyclic_gc_paused():
        return function(*args, _background_factory(spectra_dir).library)


def _fit_in_background(packed, k_mode, spectra_dir, code_version) -> tuple[list[tuple], list[tuple]]:
    with cyclic_gc_paused():
        stars = [
            FitInput(star_id, name, bp_rp, spectral_type, tuple(map(FitMeasurement._make, rows)), object_type)
            for star_id, name, bp_rp, spectral_type, object_type, rows in packed
        ]
        return _packed_fits(fit_values_many(stars, k_mode, _background_factory(spectra_dir), code_version))


class PendingFits:
    """The fits of a block sent to :class:`BackgroundFits`: :meth:`result` waits for them."""

    def __init__(self, future):
        self._future = future

    def result(self) -> list[StarFit]:
        with cyclic_gc_paused():
            return _unpacked_fits(self._future.result())


# Blocks cross between the processes packed into plain tuples (each shape of field names given once, the
# provenance as JSON text): pickled as they are (a dataclass per star, a named tuple per measurement, a dict
# per prediction, nested dicts of provenance) a block took 0.2 s to send and 0.26 s to receive, five times as
# long, in this process's threads, where it held the GIL from the work that the worker is there to overlap
# (about 30 s of a 3.2 M-row ingest, by the profile).  The JSON text is then stored as it is.


#: A fit's values that cross as JSON text, and stay so (:class:`~polstd.json_text.JSONText`) until stored.
_JSON_VALUES = frozenset({"provenance", "covariance"})


def _packed_inputs(stars: list[FitInput]) -> list[tuple]:
    return [
        (s.star_id, s.name, s.bp_rp, s.spectral_type, s.object_type, list(map(tuple, s.measurements)))
        for s in stars
    ]


def _packed_fits(fits: list[StarFit]) -> tuple[list[tuple], list[tuple]]:
    """(shapes, rows): each distinct shape (a fit's value keys and its predictions' keys) once, and per fit
    its star, the index of its shape and its values (a failed fit has fewer columns than one with a model)."""
    shapes: dict[tuple, int] = {}
    rows = []
    for fit in fits:
        shape = (tuple(fit.values), tuple(tuple(p) for p in fit.predictions))
        values = tuple(json.dumps(v) if k in _JSON_VALUES else v for k, v in fit.values.items())
        predictions = [tuple(p.values()) for p in fit.predictions]
        rows.append((fit.star_id, shapes.setdefault(shape, len(shapes)), values, predictions))
    return list(shapes), rows


def _unpacked_fits(packed: tuple[list[tuple], list[tuple]]) -> list[StarFit]:
    shapes, rows = packed
    fits = []
    for star_id, shape, values, predictions in rows:
        value_keys, prediction_keys = shapes[shape]
        stored = dict(zip(value_keys, values, strict=True))
        for key in _JSON_VALUES & stored.keys():
            stored[key] = JSONText(stored[key])
        fits.append(
            StarFit(
                star_id,
                stored,
                [
                    dict(zip(keys, p, strict=True))
                    for keys, p in zip(prediction_keys, predictions, strict=True)
                ],
            )
        )
    return fits


#: Stars per task on a cluster (a task carries its stars' inputs and returns their fits).
EXECUTOR_CHUNK_STARS = 500


def _fit_on_executor(stars, k_mode, settings, code_version, *, executor, progress) -> list[StarFit]:
    """The fits on a cluster, in chunks of consecutive stars, collected in order."""
    tasks = [
        (stars[i : i + EXECUTOR_CHUNK_STARS], k_mode, settings.spectra_dir, code_version)
        for i in range(0, len(stars), EXECUTOR_CHUNK_STARS)
    ]
    fits: list[StarFit] = []
    for chunk in executor.map_ordered(_fit_chunk, tasks):
        fits += chunk
        report(progress, "fitting", len(fits), len(stars))
    return fits


def fit_dict(
    values: dict[str, Any],
    predictions: list[dict[str, Any]],
    star_name: str,
    fit_id: int | None,
    is_current: bool,
) -> dict[str, Any]:
    """The JSON form of a fit (the keys of ``polstd fit --json``) from its column values."""
    return {
        "star": star_name,
        "status": values.get("status"),
        "reason": values.get("reason"),
        "method": values.get("method"),
        "p_max": values.get("p_max"),
        "p_max_err": values.get("p_max_err"),
        "lambda_max_nm": values.get("lambda_max_nm"),
        "lambda_max_err_nm": values.get("lambda_max_err_nm"),
        "K": values.get("k"),
        "K_err": values.get("k_err"),
        "k_mode": values.get("k_mode"),
        "pa": values.get("pa"),
        "pa_err": values.get("pa_err"),
        "chi2_red": values.get("chi2_red"),
        "inflation": values.get("inflation"),
        "n_meas": values.get("n_meas"),
        "spectrum": values.get("spectrum"),
        "teff_k": values.get("teff_k"),
        "flags": [f for f in (values.get("flags") or "").split(",") if f],
        "provenance": decoded(values.get("provenance")),
        "code_version": values.get("code_version"),
        "fit_id": fit_id,
        "is_current": is_current,
        "predictions": {
            p["band"]: {
                "p": p["p"],
                "p_err": p["p_err"],
                "p_err_cov": p.get("p_err_cov"),
                "pa": p["pa"],
                "pa_err": p["pa_err"],
            }
            for p in sorted(predictions, key=lambda x: x["band"])
        },
    }
