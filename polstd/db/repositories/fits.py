"""Serkowski fits and published predictions, with their band predictions (history kept, one current per star)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session, selectinload

from polstd.db.models import BandPrediction, SerkowskiFit, Star, utcnow
from polstd.db.records import BandValue, FitRecord, PredictionRecord
from polstd.db.repositories.common import bulk_insert, chunks, columns_of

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


def fit_record(fit: SerkowskiFit) -> FitRecord:
    return FitRecord(
        **columns_of(fit, FIT_COLUMNS),
        source_name=fit.source.name if fit.source else None,
        predictions=tuple(
            PredictionRecord(**columns_of(p, PREDICTION_COLUMNS))
            for p in sorted(fit.predictions, key=lambda p: p.band)
        ),
    )


class FitRepository:
    """Fits and their predictions."""

    def __init__(self, session: Session):
        self.session = session

    def _fits(self, *conditions, order=None) -> list[FitRecord]:
        query = (
            select(SerkowskiFit)
            .where(*conditions)
            .options(selectinload(SerkowskiFit.predictions), selectinload(SerkowskiFit.source))
        )
        if order is not None:
            query = query.order_by(*order)
        return [fit_record(f) for f in self.session.scalars(query)]

    def current(self, star_ids) -> dict[int, FitRecord]:
        """The current fit of each star that has one, with its predictions."""
        out = {}
        for chunk in chunks([int(i) for i in star_ids]):
            out.update(
                {f.star_id: f for f in self._fits(SerkowskiFit.star_id.in_(chunk), SerkowskiFit.is_current)}
            )
        return out

    def history(self, star_id: int) -> list[FitRecord]:
        """Every fit of a star, newest first."""
        return self._fits(SerkowskiFit.star_id == star_id, order=(SerkowskiFit.id.desc(),))

    def by_id(self, fit_id: int) -> FitRecord | None:
        found = self._fits(SerkowskiFit.id == fit_id)
        return found[0] if found else None

    def newest_published(self, star_ids) -> dict[int, FitRecord]:
        """Each star's newest published prediction."""
        out = {}
        for chunk in chunks([int(i) for i in star_ids]):
            for f in self._fits(
                SerkowskiFit.star_id.in_(chunk),
                SerkowskiFit.method == "published",
                order=(SerkowskiFit.created_at, SerkowskiFit.id),
            ):
                out[f.star_id] = f
        return out

    def band_values(self, star_ids, bands) -> dict[int, dict[str, BandValue]]:
        """What each star's set values are now, per band: the current fit's prediction when it has one for
        the band, else the newest published prediction.  ``star_ids=None`` reads the whole table (no IN lists);
        stars without any prediction are then absent."""
        ids = None if star_ids is None else [int(i) for i in star_ids]
        out: dict[int, dict[str, BandValue]] = {} if ids is None else {i: {} for i in ids}
        columns = (
            SerkowskiFit.star_id,
            BandPrediction.band,
            BandPrediction.p,
            BandPrediction.p_err,
            BandPrediction.pa,
            BandPrediction.pa_err,
            SerkowskiFit.method,
            SerkowskiFit.id,
        )
        for chunk in [None] if ids is None else chunks(ids):
            stars = [] if chunk is None else [SerkowskiFit.star_id.in_(chunk)]
            published = (
                select(*columns)
                .join(SerkowskiFit)
                .where(*stars, SerkowskiFit.method == "published", BandPrediction.band.in_(list(bands)))
                .order_by(SerkowskiFit.created_at, SerkowskiFit.id)
            )
            current = (
                select(*columns)
                .join(SerkowskiFit)
                .where(*stars, SerkowskiFit.is_current, BandPrediction.band.in_(list(bands)))
            )
            for query in (
                published,
                current,
            ):  # later rows win: current over published, newest published last
                for row in self.session.execute(query):
                    out.setdefault(row[0], {})[row[1]] = BandValue(*row[2:])
        return out

    def current_flags(self) -> dict[int, str]:
        """Every star's current fit's flags (whole table)."""
        return dict(
            self.session.execute(
                select(SerkowskiFit.star_id, SerkowskiFit.flags).where(SerkowskiFit.is_current)
            ).all()
        )

    def insert(self, fits: list[dict[str, Any]], predictions: list[list[dict[str, Any]]]) -> list[int]:
        """Bulk-insert fits (and their predictions); a fit with ``is_current`` replaces its star's current fit."""
        if not fits:
            return []
        stars = [f["star_id"] for f in fits]
        if len(set(stars)) != len(stars):
            raise ValueError("insert takes at most one fit per star")
        for chunk in chunks([f["star_id"] for f in fits if f["is_current"]]):
            self.session.execute(
                update(SerkowskiFit)
                .where(SerkowskiFit.star_id.in_(chunk), SerkowskiFit.is_current)
                .values(is_current=False)
            )
        now = utcnow()
        bulk_insert(self.session, SerkowskiFit, [{"created_at": now, **f} for f in fits])
        # One fit per star in a batch, all stamped ``now``: that pair identifies the new rows on every backend
        # (cheaper than an ordered RETURNING for thousands of rows).
        by_star = {}
        for chunk in chunks(stars):
            by_star.update(
                {
                    star_id: fit_id
                    for fit_id, star_id in self.session.execute(
                        select(SerkowskiFit.id, SerkowskiFit.star_id).where(
                            SerkowskiFit.star_id.in_(chunk), SerkowskiFit.created_at == now
                        )
                    )
                }
            )
        ids = [by_star[star_id] for star_id in stars]
        rows = [
            {"fit_id": fit_id, **p} for fit_id, preds in zip(ids, predictions, strict=True) for p in preds
        ]
        if rows:
            bulk_insert(self.session, BandPrediction, rows)
        return ids

    def star_inputs(self, star_ids) -> dict[int, tuple]:
        """(name, BP−RP, spectral type, object type) of each star: what a refit needs besides the measurements."""
        out = {}
        for chunk in chunks([int(i) for i in star_ids]):
            for row in self.session.execute(
                select(Star.id, Star.name, Star.bp_rp, Star.spectral_type, Star.object_type).where(
                    Star.id.in_(chunk)
                )
            ):
                out[row[0]] = tuple(row[1:])
        return out
