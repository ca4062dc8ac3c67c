"""The polstd catalog schema (SQLAlchemy 2 ORM).

Designed for the whole product so that later work only adds Alembic
revisions: stars and their identifiers, provenance (literature catalogs and
observing nights, with their files), measurements, Serkowski fits with their
band predictions (history kept, one current fit per star), HONIR
instrument constants, calibrator sets, saved selections, Gaia neighbours,
and saved budget runs.

Units: polarization in percent, angles in degrees (PA east of north), wavelengths
in nm, coordinates ICRS degrees.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    Date,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship, validates

from polstd.names import MAX_NAME_LENGTH, check_name

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> dt.datetime:
    """Current time, timezone-aware UTC."""
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator):
    """A time stored in UTC on every backend and read back as an aware UTC datetime.

    SQLite has no time zones: without this an aware time with an offset (``+09:00``) would be stored as its
    local clock reading, 9 h wrong.  A naive time is taken as UTC (polstd's convention, :mod:`polstd.times`).
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value, dialect):
        if value is None:
            return None
        if value.tzinfo is None:
            value = value.replace(tzinfo=dt.UTC)
        value = value.astimezone(dt.UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value, dialect):
        if value is None:
            return None
        return value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)


class Base(DeclarativeBase):
    """Declarative base with the naming convention Alembic relies on."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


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

    __tablename__ = "stars"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), unique=True, comment="canonical name")
    ra_deg: Mapped[float] = mapped_column(Float, comment="ICRS right ascension, deg")
    dec_deg: Mapped[float] = mapped_column(Float, comment="ICRS declination, deg")
    ecl_lat_deg: Mapped[float | None] = mapped_column(Float, comment="ecliptic latitude, deg")
    gaia_source_id: Mapped[int | None] = mapped_column(BigInteger, unique=True, comment="Gaia DR3 source_id")
    gaia_g: Mapped[float | None] = mapped_column(Float, comment="Gaia G, mag")
    bp_rp: Mapped[float | None] = mapped_column(Float, comment="Gaia BP-RP, mag")
    ruwe: Mapped[float | None] = mapped_column(Float)
    parallax_mas: Mapped[float | None] = mapped_column(Float)
    parallax_err_mas: Mapped[float | None] = mapped_column(Float)
    distance_pc: Mapped[float | None] = mapped_column(Float)
    v_mag: Mapped[float | None] = mapped_column(Float, comment="V, mag")
    object_type: Mapped[str | None] = mapped_column(String(64), comment="SIMBAD-style object type")
    spectral_type: Mapped[str | None] = mapped_column(String(64))
    position_epoch: Mapped[float | None] = mapped_column(Float, comment="epoch of the position, Julian year")
    position_precision_arcsec: Mapped[float | None] = mapped_column(
        Float, comment="position uncertainty, arcsec"
    )
    pmra_mas_yr: Mapped[float | None] = mapped_column(Float, comment="proper motion in RA (× cos δ), mas/yr")
    pmdec_mas_yr: Mapped[float | None] = mapped_column(Float, comment="proper motion in Dec, mas/yr")
    position_source: Mapped[str | None] = mapped_column(String(64), comment="catalog | Gaia DR3 | SIMBAD")
    flags: Mapped[str] = mapped_column(
        String(256), default="", server_default="", comment="comma-separated flags (e.g. variable)"
    )
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(
        UTCDateTime(),
        default=utcnow,
        onupdate=utcnow,
        index=True,  # indexed: the service's catalog version
    )

    identifiers: Mapped[list[Identifier]] = relationship(
        back_populates="star", cascade="all, delete-orphan", passive_deletes=True
    )
    measurements: Mapped[list[Measurement]] = relationship(back_populates="star", passive_deletes=True)
    fits: Mapped[list[SerkowskiFit]] = relationship(back_populates="star", passive_deletes=True)


class Identifier(NamedRow, Base):
    """One of a star's names; ``normalized`` (case-folded, whitespace collapsed) is unique."""

    name_kind = "identifier"

    __tablename__ = "identifiers"

    id: Mapped[int] = mapped_column(primary_key=True)
    star_id: Mapped[int] = mapped_column(ForeignKey("stars.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), comment="as written by the source")
    normalized: Mapped[str] = mapped_column(String(128), unique=True)

    star: Mapped[Star] = relationship(back_populates="identifiers")


class Source(NamedRow, Base):
    """Provenance of measurements: a literature catalog, an observing night, built-in data, a user file."""

    name_kind = "source"

    __tablename__ = "sources"
    __table_args__ = (CheckConstraint("kind IN ('literature', 'night', 'builtin', 'user')", name="kind"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), unique=True)
    reference: Mapped[str | None] = mapped_column(Text, comment="citation")
    bibcode: Mapped[str | None] = mapped_column(String(32))
    instrument: Mapped[str | None] = mapped_column(String(64))
    telescope: Mapped[str | None] = mapped_column(String(64))
    site: Mapped[str | None] = mapped_column(String(64))
    night_date: Mapped[dt.date | None] = mapped_column(Date, comment="local date at the start of the night")
    constants_version: Mapped[str | None] = mapped_column(String(32))
    meta: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    ingested_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)

    files: Mapped[list[SourceFile]] = relationship(
        back_populates="source", cascade="all, delete-orphan", passive_deletes=True
    )


class SourceFile(Base):
    """A file a source was ingested from, with its SHA-256: a content is ingested once, whatever its file
    name (the unique key makes two concurrent ingests of one content a conflict, not two copies)."""

    __tablename__ = "source_files"

    id: Mapped[int] = mapped_column(primary_key=True)
    source_id: Mapped[int] = mapped_column(ForeignKey("sources.id", ondelete="CASCADE"), index=True)
    file_name: Mapped[str] = mapped_column(String(512))
    sha256: Mapped[str] = mapped_column(String(64), unique=True)

    source: Mapped[Source] = relationship(back_populates="files")


class Measurement(Base):
    """One polarization measurement of a star in one filter (percent, degrees).

    Either (q, u, σq, σu) or (p, σp, PA, σPA) or both are given.
    ``kind`` tells a single measurement from an individual HONIR set and from
    the combination of a night's sets.
    """

    __tablename__ = "measurements"
    __table_args__ = (
        CheckConstraint("kind IN ('single', 'set', 'combined')", name="kind"),
        Index("ix_measurements_star_filter", "star_id", "filter_name"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    star_id: Mapped[int] = mapped_column(ForeignKey("stars.id", ondelete="CASCADE"), index=True)
    source_id: Mapped[int] = mapped_column(ForeignKey("sources.id", ondelete="CASCADE"), index=True)
    filter_name: Mapped[str] = mapped_column(String(48), comment="filter or band name")
    wavelength_nm: Mapped[float | None] = mapped_column(
        Float, comment="effective or monochromatic wavelength"
    )
    q: Mapped[float | None] = mapped_column(Float, comment="percent")
    u: Mapped[float | None] = mapped_column(Float, comment="percent")
    q_err: Mapped[float | None] = mapped_column(Float)
    u_err: Mapped[float | None] = mapped_column(Float)
    p: Mapped[float | None] = mapped_column(Float, comment="percent")
    p_err: Mapped[float | None] = mapped_column(Float)
    pa: Mapped[float | None] = mapped_column(Float, comment="deg east of north, [0, 180)")
    pa_err: Mapped[float | None] = mapped_column(Float)
    epoch: Mapped[dt.datetime | None] = mapped_column(UTCDateTime())
    set_number: Mapped[int | None] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16), default="single")
    original_reference: Mapped[str | None] = mapped_column(String(128), comment="paper the value comes from")
    constants_version: Mapped[str | None] = mapped_column(String(32))
    flags: Mapped[str] = mapped_column(String(256), default="", comment="comma-separated flags")

    star: Mapped[Star] = relationship(back_populates="measurements")
    source: Mapped[Source] = relationship()


class SerkowskiFit(Base):
    """A Serkowski-law fit of a star, or a published prediction (``method='published'``).

    Every refit adds a row; ``is_current`` marks the one in use (at most one
    per star, enforced by a partial unique index).
    """

    __tablename__ = "fits"
    __table_args__ = (
        CheckConstraint("method IN ('serkowski', 'published')", name="method"),
        Index(
            "uq_fits_current_star",
            "star_id",
            unique=True,
            sqlite_where=text("is_current"),
            postgresql_where=text("is_current"),
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    star_id: Mapped[int] = mapped_column(ForeignKey("stars.id", ondelete="CASCADE"), index=True)
    source_id: Mapped[int | None] = mapped_column(ForeignKey("sources.id", ondelete="SET NULL"), index=True)
    method: Mapped[str] = mapped_column(String(16), default="serkowski")
    is_current: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    status: Mapped[str] = mapped_column(
        String(24), comment="ok | lambda_max_fixed | underdetermined | failed | published"
    )
    reason: Mapped[str | None] = mapped_column(Text)
    k_mode: Mapped[str | None] = mapped_column(String(16), comment="1.15 | wilking | whittet | free")
    p_max: Mapped[float | None] = mapped_column(Float)
    p_max_err: Mapped[float | None] = mapped_column(Float)
    lambda_max_nm: Mapped[float | None] = mapped_column(Float)
    lambda_max_err_nm: Mapped[float | None] = mapped_column(Float)
    k: Mapped[float | None] = mapped_column(Float)
    k_err: Mapped[float | None] = mapped_column(Float)
    pa: Mapped[float | None] = mapped_column(Float)
    pa_err: Mapped[float | None] = mapped_column(Float)
    q_max: Mapped[float | None] = mapped_column(Float)
    u_max: Mapped[float | None] = mapped_column(Float)
    chi2_red: Mapped[float | None] = mapped_column(Float)
    inflation: Mapped[float | None] = mapped_column(Float)
    n_meas: Mapped[int | None] = mapped_column(Integer)
    spectrum: Mapped[str | None] = mapped_column(
        String(128), comment="stellar spectrum used in band averages"
    )
    teff_k: Mapped[float | None] = mapped_column(Float)
    covariance: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    code_version: Mapped[str | None] = mapped_column(String(64))
    flags: Mapped[str] = mapped_column(
        String(256),
        default="",
        server_default="",
        comment="comma-separated flags (poor_fit, variable, lambda_max_prior)",
    )
    provenance: Mapped[dict[str, Any] | None] = mapped_column(
        JSON, comment="what the fit was made from: measurement ids, sources, constants versions, prior"
    )

    star: Mapped[Star] = relationship(back_populates="fits")
    source: Mapped[Source | None] = relationship()
    predictions: Mapped[list[BandPrediction]] = relationship(
        back_populates="fit", cascade="all, delete-orphan", passive_deletes=True
    )


class BandPrediction(Base):
    """Predicted polarization of a star in a band (percent, degrees)."""

    __tablename__ = "band_predictions"
    __table_args__ = (UniqueConstraint("fit_id", "band"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    fit_id: Mapped[int] = mapped_column(ForeignKey("fits.id", ondelete="CASCADE"), index=True)
    band: Mapped[str] = mapped_column(String(16), comment="CGI band '1'..'4'")
    p: Mapped[float] = mapped_column(Float)
    p_err: Mapped[float] = mapped_column(Float)
    p_err_cov: Mapped[float | None] = mapped_column(Float, comment="σp from the full covariance")
    pa: Mapped[float] = mapped_column(Float)
    pa_err: Mapped[float] = mapped_column(Float)
    q: Mapped[float | None] = mapped_column(Float)
    u: Mapped[float | None] = mapped_column(Float)

    fit: Mapped[SerkowskiFit] = relationship(back_populates="predictions")


class HonirConstants(Base):
    """A versioned HONIR calibration constant set, one row per band."""

    __tablename__ = "honir_constants"
    __table_args__ = (UniqueConstraint("version", "band"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    version: Mapped[str] = mapped_column(String(32))
    band: Mapped[str] = mapped_column(String(8))
    efficiency: Mapped[float] = mapped_column(Float, comment="polarization efficiency (fraction)")
    q_inst: Mapped[float] = mapped_column(Float, comment="instrumental q, percent")
    u_inst: Mapped[float] = mapped_column(Float, comment="instrumental u, percent")
    pa_zero_deg: Mapped[float] = mapped_column(Float, comment="position-angle zero point, deg")
    note: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)


class CalibratorSet(NamedRow, Base):
    """A set of three calibrators (one weak, two polarized) for one scenario."""

    name_kind = "set"

    __tablename__ = "calibrator_sets"
    __table_args__ = (CheckConstraint("scenario IN ('fpm', 'nd', 'reference')", name="scenario"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), unique=True)
    scenario: Mapped[str] = mapped_column(String(16))
    band: Mapped[str | None] = mapped_column(String(16), comment="band the set was chosen for; NULL = any")
    description: Mapped[str | None] = mapped_column(Text)
    builtin: Mapped[bool] = mapped_column(Boolean, default=False)
    calibrator_noise_pct: Mapped[float | None] = mapped_column(Float, comment="default photometric noise, %")
    dither: Mapped[bool] = mapped_column(Boolean, default=True, comment="dithered observations by default")
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    watched: Mapped[bool] = mapped_column(
        Boolean,
        default=False,
        server_default=text("false"),
        comment="re-run its saved budgets when a fit moves",
    )

    members: Mapped[list[CalibratorSetMember]] = relationship(
        back_populates="calibrator_set",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="CalibratorSetMember.position",
    )


class CalibratorSetMember(Base):
    """A member of a calibrator set: a catalog star, or fixed reference values (star_id NULL)."""

    __tablename__ = "calibrator_set_members"
    __table_args__ = (
        UniqueConstraint("set_id", "position"),
        CheckConstraint("role IN ('weak', 'polarized')", name="role"),
        CheckConstraint(
            "star_id IS NOT NULL OR (label IS NOT NULL AND p_pct IS NOT NULL "
            "AND p_err_pct IS NOT NULL AND pa_deg IS NOT NULL AND pa_err_deg IS NOT NULL)",
            name="star_or_values",
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    set_id: Mapped[int] = mapped_column(ForeignKey("calibrator_sets.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer, comment="1 = weak, 2-3 = polarized")
    role: Mapped[str] = mapped_column(String(16))
    star_id: Mapped[int | None] = mapped_column(ForeignKey("stars.id", ondelete="RESTRICT"), index=True)
    label: Mapped[str | None] = mapped_column(String(128))
    p_pct: Mapped[float | None] = mapped_column(Float)
    p_err_pct: Mapped[float | None] = mapped_column(Float)
    pa_deg: Mapped[float | None] = mapped_column(Float)
    pa_err_deg: Mapped[float | None] = mapped_column(Float)

    calibrator_set: Mapped[CalibratorSet] = relationship(back_populates="members")
    star: Mapped[Star | None] = relationship()


class Selection(NamedRow, Base):
    """A saved candidate selection (the criteria used and its members)."""

    name_kind = "selection"

    __tablename__ = "selections"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), unique=True)
    criteria: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)

    members: Mapped[list[SelectionMember]] = relationship(
        back_populates="selection", cascade="all, delete-orphan", passive_deletes=True
    )


class SelectionMember(Base):
    """A star in a saved selection, with its sample (faint|bright) and class (polarized|weak)."""

    __tablename__ = "selection_members"
    __table_args__ = (UniqueConstraint("selection_id", "star_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    selection_id: Mapped[int] = mapped_column(ForeignKey("selections.id", ondelete="CASCADE"), index=True)
    star_id: Mapped[int] = mapped_column(ForeignKey("stars.id", ondelete="CASCADE"), index=True)
    sample: Mapped[str | None] = mapped_column(String(16))
    pol_class: Mapped[str | None] = mapped_column(String(16))

    selection: Mapped[Selection] = relationship(back_populates="members")


class GaiaNeighbour(Base):
    """A Gaia DR3 source within the neighbour radius of a star."""

    __tablename__ = "gaia_neighbours"
    __table_args__ = (UniqueConstraint("star_id", "source_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    star_id: Mapped[int] = mapped_column(ForeignKey("stars.id", ondelete="CASCADE"), index=True)
    source_id: Mapped[int] = mapped_column(BigInteger)
    separation_arcsec: Mapped[float] = mapped_column(Float)
    g_mag: Mapped[float | None] = mapped_column(Float)


class BudgetRun(Base):
    """A saved ``polstd budget`` run: its full configuration, seed, code version and results."""

    __tablename__ = "budget_runs"

    id: Mapped[int] = mapped_column(primary_key=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    set_name: Mapped[str] = mapped_column(String(64), index=True)
    band: Mapped[str] = mapped_column(String(16))
    seed: Mapped[int] = mapped_column(BigInteger)
    realizations: Mapped[int] = mapped_column(BigInteger)
    code_version: Mapped[str] = mapped_column(String(64))
    config: Mapped[dict[str, Any]] = mapped_column(JSON)
    results: Mapped[dict[str, Any]] = mapped_column(JSON)


class InstrumentConvention(Base):
    """A version of the roll convention: the sign of the roll in θ' = θ ∓ PA_APER (``minus``, ``plus``, or
    ``robust``: plans hold under both), the axis offset and their sources.  The newest is current."""

    __tablename__ = "instrument_conventions"

    id: Mapped[int] = mapped_column(primary_key=True)
    version: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    sign: Mapped[str] = mapped_column(String(16))
    axis_offset_deg: Mapped[float] = mapped_column(Float)
    description: Mapped[str] = mapped_column(Text)
    sources: Mapped[dict[str, Any]] = mapped_column(JSON)


class Plan(NamedRow, Base):
    """A saved ``polstd plan`` result: the members' dates and rolls, under a convention version."""

    name_kind = "plan"

    __tablename__ = "plans"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), unique=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    set_name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), index=True)
    band: Mapped[str] = mapped_column(String(16))
    objective: Mapped[str] = mapped_column(String(32))
    convention_version: Mapped[str] = mapped_column(String(64))
    code_version: Mapped[str] = mapped_column(String(64))
    member_rolls: Mapped[list[list[float]]] = mapped_column(JSON)
    plan: Mapped[dict[str, Any]] = mapped_column(JSON)


class SimbadObject(Base):
    """A SIMBAD answer for one name (cached: a name is asked once, found or not)."""

    __tablename__ = "simbad_objects"

    id: Mapped[int] = mapped_column(primary_key=True)
    query: Mapped[str] = mapped_column(String(128), unique=True, comment="the name asked, normalized")
    found: Mapped[bool] = mapped_column(Boolean)
    main_id: Mapped[str | None] = mapped_column(String(128))
    ra_deg: Mapped[float | None] = mapped_column(Float, comment="ICRS, epoch J2000")
    dec_deg: Mapped[float | None] = mapped_column(Float)
    coo_err_arcsec: Mapped[float | None] = mapped_column(Float, comment="position error (major axis), arcsec")
    pmra_mas_yr: Mapped[float | None] = mapped_column(Float)
    pmdec_mas_yr: Mapped[float | None] = mapped_column(Float)
    parallax_mas: Mapped[float | None] = mapped_column(Float)
    v_mag: Mapped[float | None] = mapped_column(Float)
    spectral_type: Mapped[str | None] = mapped_column(String(64))
    object_type: Mapped[str | None] = mapped_column(String(64))
    identifiers: Mapped[list[Any] | None] = mapped_column(JSON, comment="every SIMBAD identifier")
    fetched_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)


class User(NamedRow, Base):
    """An account of the team service: ``observer`` (ingest, run, create sets) or ``admin``."""

    name_kind = "user"

    __tablename__ = "users"
    __table_args__ = (CheckConstraint("role IN ('observer', 'admin')", name="role"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    password_hash: Mapped[str | None] = mapped_column(Text, comment="scrypt; None: tokens only")
    disabled: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)


class ApiToken(Base):
    """A bearer token of a user (only its SHA-256 is stored: the token is shown once)."""

    __tablename__ = "api_tokens"

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    label: Mapped[str | None] = mapped_column(String(MAX_NAME_LENGTH))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    revoked_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime())


class WebSession(Base):
    """A browser session after a login (the cookie's SHA-256) and its CSRF token."""

    __tablename__ = "web_sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    expires_at: Mapped[dt.datetime] = mapped_column(UTCDateTime())


class Job(Base):
    """A budget, suggestion or ingest run by the service's workers, never inside a request."""

    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint("state IN ('queued', 'running', 'done', 'failed', 'cancelled')", name="state"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))
    state: Mapped[str] = mapped_column(String(16), index=True)
    progress: Mapped[float] = mapped_column(Float, default=0.0, comment="0-1")
    owner: Mapped[str | None] = mapped_column(String(MAX_NAME_LENGTH), comment="user name; None: anonymous")
    submitted_at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow)
    started_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime())
    finished_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime())
    heartbeat_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime(), comment="the runner's last sign")
    runner: Mapped[str | None] = mapped_column(String(64), comment="the server process that claimed it")
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    error: Mapped[str | None] = mapped_column(Text)
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)


class JobFile(Base):
    """A file uploaded with a job (a HONIR night, a measurement table), kept with the job in the database so
    that whichever server claims the job can read it.  ``name`` is the client's file name, cleaned
    (:func:`polstd.names.upload_name`): it names the file in messages, never a path."""

    __tablename__ = "job_files"

    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(MAX_NAME_LENGTH))
    content: Mapped[bytes] = mapped_column(LargeBinary)


class AuditEntry(Base):
    """Who ingested, created, deleted or ran what, and when."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[dt.datetime] = mapped_column(UTCDateTime(), default=utcnow, index=True)
    user_name: Mapped[str | None] = mapped_column(String(MAX_NAME_LENGTH))
    action: Mapped[str] = mapped_column(String(32))
    object: Mapped[str] = mapped_column(String(512))
    details: Mapped[dict[str, Any] | None] = mapped_column(JSON)
