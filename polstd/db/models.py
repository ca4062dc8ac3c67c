"""The polstd catalog's ORM classes (SQLAlchemy 2), mapped onto the tables of :mod:`polstd.db.tables`.

The schema (columns, types, defaults, constraints, indexes) is defined once, in :mod:`polstd.db.tables`; a
class here adds what the ORM gives: typed attributes, relationships and the name validation of
:func:`polstd.names.check_name`.  The writers and the use cases that navigate between rows use these
classes; listings read the tables directly.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy.orm import DeclarativeBase, Mapped, relationship, validates

from polstd.db import tables
from polstd.db.tables import NAMING_CONVENTION, UTCDateTime, utcnow
from polstd.names import check_name

__all__ = ["NAMING_CONVENTION", "UTCDateTime", "utcnow"]  # extended below by every mapped class


class Base(DeclarativeBase):
    """Declarative base over :data:`polstd.db.tables.metadata` (each class maps one of its tables)."""

    metadata = tables.metadata


class NamedRow:
    """A row whose ``name`` follows :func:`polstd.names.check_name` (the same limits on both backends)."""

    #: What the name is the name of, in messages ("star name: longer than 128 characters").
    name_kind = "row"

    @validates("name")
    def _check_name(self, key: str, value: str) -> str:
        return check_name(value, field=f"{self.name_kind} name")


class Star(NamedRow, Base):
    """A candidate or adopted polarimetric standard star."""

    name_kind = "star"

    __table__ = tables.stars

    id: Mapped[int]
    name: Mapped[str]
    ra_deg: Mapped[float]
    dec_deg: Mapped[float]
    ecl_lat_deg: Mapped[float | None]
    gaia_source_id: Mapped[int | None]
    gaia_g: Mapped[float | None]
    bp_rp: Mapped[float | None]
    ruwe: Mapped[float | None]
    parallax_mas: Mapped[float | None]
    parallax_err_mas: Mapped[float | None]
    distance_pc: Mapped[float | None]
    v_mag: Mapped[float | None]
    object_type: Mapped[str | None]
    spectral_type: Mapped[str | None]
    position_epoch: Mapped[float | None]
    position_precision_arcsec: Mapped[float | None]
    pmra_mas_yr: Mapped[float | None]
    pmdec_mas_yr: Mapped[float | None]
    position_source: Mapped[str | None]
    flags: Mapped[str]
    created_at: Mapped[dt.datetime]
    updated_at: Mapped[dt.datetime]

    identifiers: Mapped[list[Identifier]] = relationship(
        back_populates="star", cascade="all, delete-orphan", passive_deletes=True
    )
    measurements: Mapped[list[Measurement]] = relationship(back_populates="star", passive_deletes=True)
    fits: Mapped[list[SerkowskiFit]] = relationship(back_populates="star", passive_deletes=True)


class Identifier(NamedRow, Base):
    """One of a star's names; ``normalized`` (case-folded, whitespace collapsed) is unique."""

    name_kind = "identifier"

    __table__ = tables.identifiers

    id: Mapped[int]
    star_id: Mapped[int]
    name: Mapped[str]
    normalized: Mapped[str]

    star: Mapped[Star] = relationship(back_populates="identifiers")


class Source(NamedRow, Base):
    """Provenance of measurements: a literature catalog, an observing night, built-in data, a user file."""

    name_kind = "source"

    __table__ = tables.sources

    id: Mapped[int]
    kind: Mapped[str]
    name: Mapped[str]
    reference: Mapped[str | None]
    bibcode: Mapped[str | None]
    instrument: Mapped[str | None]
    telescope: Mapped[str | None]
    site: Mapped[str | None]
    night_date: Mapped[dt.date | None]
    constants_version: Mapped[str | None]
    meta: Mapped[dict[str, Any] | None]
    ingested_at: Mapped[dt.datetime]

    files: Mapped[list[SourceFile]] = relationship(
        back_populates="source", cascade="all, delete-orphan", passive_deletes=True
    )


class SourceFile(Base):
    """A file a source was ingested from, with its SHA-256: a content is ingested once, whatever its file
    name (the unique key makes two concurrent ingests of one content a conflict, not two copies)."""

    __table__ = tables.source_files

    id: Mapped[int]
    source_id: Mapped[int]
    file_name: Mapped[str]
    sha256: Mapped[str]

    source: Mapped[Source] = relationship(back_populates="files")


class Measurement(Base):
    """One polarization measurement of a star in one filter (percent, degrees).

    Either (q, u, σq, σu) or (p, σp, PA, σPA) or both are given.
    ``kind`` tells a single measurement from an individual HONIR set and from
    the combination of a night's sets.
    """

    __table__ = tables.measurements

    id: Mapped[int]
    star_id: Mapped[int]
    source_id: Mapped[int]
    filter_name: Mapped[str]
    wavelength_nm: Mapped[float | None]
    q: Mapped[float | None]
    u: Mapped[float | None]
    q_err: Mapped[float | None]
    u_err: Mapped[float | None]
    p: Mapped[float | None]
    p_err: Mapped[float | None]
    pa: Mapped[float | None]
    pa_err: Mapped[float | None]
    epoch: Mapped[dt.datetime | None]
    set_number: Mapped[int | None]
    kind: Mapped[str]
    original_reference: Mapped[str | None]
    constants_version: Mapped[str | None]
    flags: Mapped[str]

    star: Mapped[Star] = relationship(back_populates="measurements")
    source: Mapped[Source] = relationship()


class SerkowskiFit(Base):
    """A Serkowski-law fit of a star, or a published prediction (``method='published'``).

    Every refit adds a row; ``is_current`` marks the one in use (at most one
    per star, enforced by a partial unique index).
    """

    __table__ = tables.fits

    id: Mapped[int]
    star_id: Mapped[int]
    source_id: Mapped[int | None]
    method: Mapped[str]
    is_current: Mapped[bool]
    created_at: Mapped[dt.datetime]
    status: Mapped[str]
    reason: Mapped[str | None]
    k_mode: Mapped[str | None]
    p_max: Mapped[float | None]
    p_max_err: Mapped[float | None]
    lambda_max_nm: Mapped[float | None]
    lambda_max_err_nm: Mapped[float | None]
    k: Mapped[float | None]
    k_err: Mapped[float | None]
    pa: Mapped[float | None]
    pa_err: Mapped[float | None]
    q_max: Mapped[float | None]
    u_max: Mapped[float | None]
    chi2_red: Mapped[float | None]
    inflation: Mapped[float | None]
    n_meas: Mapped[int | None]
    spectrum: Mapped[str | None]
    teff_k: Mapped[float | None]
    covariance: Mapped[dict[str, Any] | None]
    code_version: Mapped[str | None]
    flags: Mapped[str]
    provenance: Mapped[dict[str, Any] | None]

    star: Mapped[Star] = relationship(back_populates="fits")
    source: Mapped[Source | None] = relationship()
    predictions: Mapped[list[BandPrediction]] = relationship(
        back_populates="fit", cascade="all, delete-orphan", passive_deletes=True
    )


class BandPrediction(Base):
    """Predicted polarization of a star in a band (percent, degrees)."""

    __table__ = tables.band_predictions

    id: Mapped[int]
    fit_id: Mapped[int]
    band: Mapped[str]
    p: Mapped[float]
    p_err: Mapped[float]
    p_err_cov: Mapped[float | None]
    pa: Mapped[float]
    pa_err: Mapped[float]
    q: Mapped[float | None]
    u: Mapped[float | None]

    fit: Mapped[SerkowskiFit] = relationship(back_populates="predictions")


class HonirConstants(Base):
    """A versioned HONIR calibration constant set, one row per band."""

    __table__ = tables.honir_constants

    id: Mapped[int]
    version: Mapped[str]
    band: Mapped[str]
    efficiency: Mapped[float]
    q_inst: Mapped[float]
    u_inst: Mapped[float]
    pa_zero_deg: Mapped[float]
    note: Mapped[str | None]
    created_at: Mapped[dt.datetime]


class CalibratorSet(NamedRow, Base):
    """A set of three calibrators (one weak, two polarized) for one scenario."""

    name_kind = "set"

    __table__ = tables.calibrator_sets

    id: Mapped[int]
    name: Mapped[str]
    scenario: Mapped[str]
    band: Mapped[str | None]
    description: Mapped[str | None]
    builtin: Mapped[bool]
    calibrator_noise_pct: Mapped[float | None]
    dither: Mapped[bool]
    created_at: Mapped[dt.datetime]
    watched: Mapped[bool]

    members: Mapped[list[CalibratorSetMember]] = relationship(
        back_populates="calibrator_set",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="CalibratorSetMember.position",
    )


class CalibratorSetMember(Base):
    """A member of a calibrator set: a catalog star, or fixed reference values (star_id NULL)."""

    __table__ = tables.calibrator_set_members

    id: Mapped[int]
    set_id: Mapped[int]
    position: Mapped[int]
    role: Mapped[str]
    star_id: Mapped[int | None]
    label: Mapped[str | None]
    p_pct: Mapped[float | None]
    p_err_pct: Mapped[float | None]
    pa_deg: Mapped[float | None]
    pa_err_deg: Mapped[float | None]

    calibrator_set: Mapped[CalibratorSet] = relationship(back_populates="members")
    star: Mapped[Star | None] = relationship()


class Selection(NamedRow, Base):
    """A saved candidate selection (the criteria used and its members)."""

    name_kind = "selection"

    __table__ = tables.selections

    id: Mapped[int]
    name: Mapped[str]
    criteria: Mapped[dict[str, Any]]
    created_at: Mapped[dt.datetime]

    members: Mapped[list[SelectionMember]] = relationship(
        back_populates="selection", cascade="all, delete-orphan", passive_deletes=True
    )


class SelectionMember(Base):
    """A star in a saved selection, with its sample (faint|bright) and class (polarized|weak)."""

    __table__ = tables.selection_members

    id: Mapped[int]
    selection_id: Mapped[int]
    star_id: Mapped[int]
    sample: Mapped[str | None]
    pol_class: Mapped[str | None]

    selection: Mapped[Selection] = relationship(back_populates="members")


class GaiaNeighbour(Base):
    """A Gaia DR3 source within the neighbour radius of a star."""

    __table__ = tables.gaia_neighbours

    id: Mapped[int]
    star_id: Mapped[int]
    source_id: Mapped[int]
    separation_arcsec: Mapped[float]
    g_mag: Mapped[float | None]


class BudgetRun(Base):
    """A saved ``polstd budget`` run: its full configuration, seed, code version and results."""

    __table__ = tables.budget_runs

    id: Mapped[int]
    created_at: Mapped[dt.datetime]
    set_name: Mapped[str]
    band: Mapped[str]
    seed: Mapped[int]
    realizations: Mapped[int]
    code_version: Mapped[str]
    config: Mapped[dict[str, Any]]
    results: Mapped[dict[str, Any]]


class InstrumentConvention(Base):
    """A version of the roll convention: the sign of the roll in θ' = θ ∓ PA_APER (``minus``, ``plus``, or
    ``robust``: plans hold under both), the axis offset and their sources.  The newest is current."""

    __table__ = tables.instrument_conventions

    id: Mapped[int]
    version: Mapped[str]
    created_at: Mapped[dt.datetime]
    sign: Mapped[str]
    axis_offset_deg: Mapped[float]
    description: Mapped[str]
    sources: Mapped[dict[str, Any]]


class Plan(NamedRow, Base):
    """A saved ``polstd plan`` result: the members' dates and rolls, under a convention version."""

    name_kind = "plan"

    __table__ = tables.plans

    id: Mapped[int]
    name: Mapped[str]
    created_at: Mapped[dt.datetime]
    set_name: Mapped[str]
    band: Mapped[str]
    objective: Mapped[str]
    convention_version: Mapped[str]
    code_version: Mapped[str]
    member_rolls: Mapped[list[list[float]]]
    plan: Mapped[dict[str, Any]]


class SimbadObject(Base):
    """A SIMBAD answer for one name (cached: a name is asked once, found or not)."""

    __table__ = tables.simbad_objects

    id: Mapped[int]
    query: Mapped[str]
    found: Mapped[bool]
    main_id: Mapped[str | None]
    ra_deg: Mapped[float | None]
    dec_deg: Mapped[float | None]
    coo_err_arcsec: Mapped[float | None]
    pmra_mas_yr: Mapped[float | None]
    pmdec_mas_yr: Mapped[float | None]
    parallax_mas: Mapped[float | None]
    v_mag: Mapped[float | None]
    spectral_type: Mapped[str | None]
    object_type: Mapped[str | None]
    identifiers: Mapped[list[Any] | None]
    fetched_at: Mapped[dt.datetime]


class User(NamedRow, Base):
    """An account of the team service: ``observer`` (ingest, run, create sets) or ``admin``."""

    name_kind = "user"

    __table__ = tables.users

    id: Mapped[int]
    name: Mapped[str]
    role: Mapped[str]
    password_hash: Mapped[str | None]
    disabled: Mapped[bool]
    created_at: Mapped[dt.datetime]


class ApiToken(Base):
    """A bearer token of a user (only its SHA-256 is stored: the token is shown once)."""

    __table__ = tables.api_tokens

    id: Mapped[int]
    user_id: Mapped[int]
    token_hash: Mapped[str]
    label: Mapped[str | None]
    created_at: Mapped[dt.datetime]
    revoked_at: Mapped[dt.datetime | None]


class WebSession(Base):
    """A browser session after a login (the cookie's SHA-256) and its CSRF token."""

    __table__ = tables.web_sessions

    id: Mapped[int]
    user_id: Mapped[int]
    token_hash: Mapped[str]
    csrf_token: Mapped[str]
    created_at: Mapped[dt.datetime]
    expires_at: Mapped[dt.datetime]


class Job(Base):
    """A budget, suggestion or ingest run by the service's workers, never inside a request."""

    __table__ = tables.jobs

    id: Mapped[int]
    kind: Mapped[str]
    state: Mapped[str]
    progress: Mapped[float]
    owner: Mapped[str | None]
    submitted_at: Mapped[dt.datetime]
    started_at: Mapped[dt.datetime | None]
    finished_at: Mapped[dt.datetime | None]
    heartbeat_at: Mapped[dt.datetime | None]
    runner: Mapped[str | None]
    cancel_requested: Mapped[bool]
    error: Mapped[str | None]
    request: Mapped[dict[str, Any]]
    result: Mapped[dict[str, Any] | None]


class JobFile(Base):
    """A file uploaded with a job (a HONIR night, a measurement table), kept with the job in the database so
    that whichever server claims the job can read it.  ``name`` is the client's file name, cleaned
    (:func:`polstd.names.upload_name`): it names the file in messages, never a path."""

    __table__ = tables.job_files

    id: Mapped[int]
    job_id: Mapped[int]
    name: Mapped[str]
    content: Mapped[bytes]


class AuditEntry(Base):
    """Who ingested, created, deleted or ran what, and when."""

    __table__ = tables.audit_log

    id: Mapped[int]
    at: Mapped[dt.datetime]
    user_name: Mapped[str | None]
    action: Mapped[str]
    object: Mapped[str]
    details: Mapped[dict[str, Any] | None]


__all__ += [
    "Base",
    "Star",
    "Identifier",
    "Source",
    "SourceFile",
    "Measurement",
    "SerkowskiFit",
    "BandPrediction",
    "HonirConstants",
    "CalibratorSet",
    "CalibratorSetMember",
    "Selection",
    "SelectionMember",
    "GaiaNeighbour",
    "BudgetRun",
    "InstrumentConvention",
    "Plan",
    "SimbadObject",
    "User",
    "ApiToken",
    "WebSession",
    "Job",
    "JobFile",
    "AuditEntry",
]
