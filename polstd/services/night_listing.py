"""The HONIR nights as they are read back: the ingested nights, one night's measurements, the constants
(``polstd nights``, ``polstd night show``, ``polstd honir constants show``, the nights pages).

Apart from :mod:`polstd.services.night_ingest` so that listing a night loads nothing of the ingest (the
fits, the matcher, astropy): 'polstd nights' took 1.7 s, most of it importing the refits.
"""

from __future__ import annotations

from polstd.errors import NotFoundError
from polstd.times import iso_utc


def list_constants(uow) -> list[dict]:
    """Every constants row, oldest first."""
    with uow:
        rows = uow.honir_constants.all()
    return [
        {
            "version": r.version,
            "band": r.band,
            "efficiency": r.efficiency,
            "q_inst": r.q_inst,
            "u_inst": r.u_inst,
            "pa_zero_deg": r.pa_zero_deg,
            "note": r.note,
            "created_at": iso_utc(r.created_at),
        }
        for r in rows
    ]


# ---- nights ----------------------------------------------------------------------------------------------


def list_nights(uow) -> list[dict]:
    """Ingested nights, newest first (a star's are named by its measurements: ``polstd star --json``)."""
    out: list[dict] = []
    with uow:
        for source in uow.sources.nights():
            stars, sets = uow.measurements.counts_of_source(source.id)
            out.append(
                {
                    "night": source.night_date.isoformat() if source.night_date else None,
                    "source": source.name,
                    "id": source.id,
                    "files": [f.file_name for f in source.files],
                    "constants_version": source.constants_version,
                    "stars": stars,
                    "sets": sets,
                    "ingested_at": iso_utc(source.ingested_at),
                }
            )
    return out


def _measurement_dict(m) -> dict:
    return {
        "star": m.star_name,
        "filter": m.filter_name,
        "kind": m.kind,
        "set": m.set_number,
        "q": m.q,
        "q_err": m.q_err,
        "u": m.u,
        "u_err": m.u_err,
        "p": m.p,
        "p_err": m.p_err,
        "pa": m.pa,
        "pa_err": m.pa_err,
        "epoch": iso_utc(m.epoch),
        "flags": m.flags,
        "constants_version": m.constants_version,
    }


def night_details(uow, night: str) -> dict:
    """One night (by date YYYY-MM-DD, source id or name) with its measurements."""
    with uow:
        for source in uow.sources.nights():
            if night in (
                str(source.id),
                source.night_date.isoformat() if source.night_date else None,
                source.name,
            ):
                rows = uow.measurements.of_source(source.id)
                return {
                    "night": source.night_date.isoformat(),
                    "source": source.name,
                    "instrument": source.instrument,
                    "telescope": source.telescope,
                    "site": source.site,
                    "constants_version": source.constants_version,
                    "files": [{"name": f.file_name, "sha256": f.sha256} for f in source.files],
                    "ingested_at": iso_utc(source.ingested_at),
                    "measurements": [_measurement_dict(m) for m in rows],
                }
    raise NotFoundError(f"no ingested night {night!r} (see 'polstd nights')")
