"""Serkowski fits and published predictions, with their band predictions (history kept, one current per star).

Core statements on :mod:`polstd.db.tables` (listings load no ORM)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import bindparam, select, update

from polstd.db.records import BandValue, FitRecord, PredictionRecord
from polstd.db.repositories.common import Repository, bulk_insert, chunks, columns_of
from polstd.db.tables import band_predictions, sources, stars, utcnow
from polstd.db.tables import fits as fits_table

FIT_COLUMNS = (
    "id",
    "star_id",
    "method",
    "is_current",
    "status",
    "reason",
    "k_mode",
    "p_max",
    "p_max_err",
    "lambda_max_nm",
    "lambda_max_err_nm",
    "k",
    "k_err",
    "pa",
    "pa_err",
    "q_max",
    "u_max",
    "chi2_red",
    "inflation",
    "n_meas",
    "spectrum",
    "teff_k",
    "code_version",
    "created_at",
    "source_id",
    "flags",
    "provenance",
)
PREDICTION_COLUMNS = ("band", "p", "p_err", "p_err_cov", "pa", "pa_err", "q", "u")


_FITS = select(*(fits_table.c[name] for name in FIT_COLUMNS), sources.c.name.label("source_name")).outerjoin(
    sources, sources.c.id == fits_table.c.source_id
)


#: A star's fits, newest first, each with its predictions by band: one row per prediction (one for a fit
#: without any), so that a star page reads its fit history in one query.
_HISTORY = (
    _FITS.add_columns(*(band_predictions.c[name].label(f"prediction_{name}") for name in PREDICTION_COLUMNS))
    .outerjoin(band_predictions, band_predictions.c.fit_id == fits_table.c.id)
    .where(fits_table.c.star_id == bindparam("star_id"))
    .order_by(fits_table.c.id.desc(), band_predictions.c.band)
)


def _fit_record(row, predictions) -> FitRecord:
    return FitRecord(
        **columns_of(row, FIT_COLUMNS), source_name=row.source_name, predictions=tuple(predictions)
    )


class FitRepository(Repository):
    """Fits and their predictions."""

    def _fits(self, *conditions, order=None) -> list[FitRecord]:
        """Fits, then their predictions in chunks (two queries: many fits' predictions joined to them would
        repeat each fit's provenance once per band)."""
        query = _FITS.where(*conditions)
        if order is not None:
            query = query.order_by(*order)
        found = self.core.execute(query).all()
        predictions: dict[int, list[PredictionRecord]] = {row.id: [] for row in found}
        for chunk in chunks(list(predictions)):
            for row in self.core.execute(
                select(band_predictions)
                .where(band_predictions.c.fit_id.in_(chunk))
                .order_by(band_predictions.c.band)
            ):
                predictions[row.fit_id].append(PredictionRecord(**columns_of(row, PREDICTION_COLUMNS)))
        return [_fit_record(row, predictions[row.id]) for row in found]

    def current(self, star_ids) -> dict[int, FitRecord]:
        """The current fit of each star that has one, with its predictions."""
        out = {}
        for chunk in chunks([int(i) for i in star_ids]):
            out.update(
                {f.star_id: f for f in self._fits(fits_table.c.star_id.in_(chunk), fits_table.c.is_current)}
            )
        return out

    def history(self, star_id: int) -> list[FitRecord]:
        """Every fit of a star, newest first (one query)."""
        rows: dict[int, Any] = {}
        predictions: dict[int, list[PredictionRecord]] = {}
        for row in self.core.execute(_HISTORY, {"star_id": star_id}):
            if row.id not in rows:
                rows[row.id], predictions[row.id] = row, []
            if row.prediction_band is not None:
                predictions[row.id].append(
                    PredictionRecord(*(getattr(row, f"prediction_{name}") for name in PREDICTION_COLUMNS))
                )
        return [_fit_record(row, predictions[fit_id]) for fit_id, row in rows.items()]

    def by_id(self, fit_id: int) -> FitRecord | None:
        found = self._fits(fits_table.c.id == fit_id)
        return found[0] if found else None

    def by_ids(self, fit_ids) -> dict[int, FitRecord]:
        """The fits of ``fit_ids`` (those that exist), with their predictions."""
        out = {}
        for chunk in chunks(sorted({int(i) for i in fit_ids})):
            out.update({f.id: f for f in self._fits(fits_table.c.id.in_(chunk))})
        return out

    def band_values(self, star_ids, bands) -> dict[int, dict[str, BandValue]]:
        """What each star's set values are now, per band: the current fit's prediction when it has one for
        the band, else the newest published prediction.  ``star_ids=None`` reads the whole table (no IN lists);
        stars without any prediction are then absent."""
        ids = None if star_ids is None else [int(i) for i in star_ids]
        out: dict[int, dict[str, BandValue]] = {} if ids is None else {i: {} for i in ids}
        columns = (
            fits_table.c.star_id,
            band_predictions.c.band,
            band_predictions.c.p,
            band_predictions.c.p_err,
            band_predictions.c.pa,
            band_predictions.c.pa_err,
            fits_table.c.method,
            fits_table.c.id,
        )
        for chunk in [None] if ids is None else chunks(ids):
            of_stars = [] if chunk is None else [fits_table.c.star_id.in_(chunk)]
            published = (
                select(*columns)
                .select_from(band_predictions.join(fits_table))
                .where(
                    *of_stars, fits_table.c.method == "published", band_predictions.c.band.in_(list(bands))
                )
                .order_by(fits_table.c.created_at, fits_table.c.id)
            )
            current = (
                select(*columns)
                .select_from(band_predictions.join(fits_table))
                .where(*of_stars, fits_table.c.is_current, band_predictions.c.band.in_(list(bands)))
            )
            for query in (
                published,
                current,
            ):  # later rows win: current over published, newest published last
                for row in self.core.execute(query):
                    out.setdefault(row[0], {})[row[1]] = BandValue(*row[2:])
        return out

    def current_flags(self) -> dict[int, str]:
        """Every star's current fit's flags (whole table)."""
        return dict(
            self.core.execute(
                select(fits_table.c.star_id, fits_table.c.flags).where(fits_table.c.is_current)
            ).all()
        )

    def insert(self, fits: list[dict[str, Any]], predictions: list[list[dict[str, Any]]]) -> list[int]:
        """Bulk-insert fits (and their predictions); a fit with ``is_current`` replaces its star's current fit."""
        if not fits:
            return []
        fitted_stars = [f["star_id"] for f in fits]
        if len(set(fitted_stars)) != len(fitted_stars):
            raise ValueError("insert takes at most one fit per star")
        for chunk in chunks([f["star_id"] for f in fits if f["is_current"]]):
            self.core.execute(
                update(fits_table)
                .where(fits_table.c.star_id.in_(chunk), fits_table.c.is_current)
                .values(is_current=False)
            )
        now = utcnow()
        bulk_insert(self.core, fits_table, [{"created_at": now, **f} for f in fits])
        # One fit per star in a batch, all stamped ``now``: that pair identifies the new rows on every backend
        # (cheaper than an ordered RETURNING for thousands of rows).
        by_star = {}
        for chunk in chunks(fitted_stars):
            by_star.update(
                {
                    star_id: fit_id
                    for fit_id, star_id in self.core.execute(
                        select(fits_table.c.id, fits_table.c.star_id).where(
                            fits_table.c.star_id.in_(chunk), fits_table.c.created_at == now
                        )
                    )
                }
            )
        ids = [by_star[star_id] for star_id in fitted_stars]
        rows = [
            {"fit_id": fit_id, **p} for fit_id, preds in zip(ids, predictions, strict=True) for p in preds
        ]
        if rows:
            bulk_insert(self.core, band_predictions, rows)
        return ids

    def star_inputs(self, star_ids) -> dict[int, tuple]:
        """(name, BP−RP, spectral type, object type) of each star: what a refit needs besides the measurements."""
        out = {}
        for chunk in chunks([int(i) for i in star_ids]):
            for row in self.core.execute(
                select(
                    stars.c.id, stars.c.name, stars.c.bp_rp, stars.c.spectral_type, stars.c.object_type
                ).where(stars.c.id.in_(chunk))
            ):
                out[row[0]] = tuple(row[1:])
        return out
