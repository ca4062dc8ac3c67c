"""The polstd catalog schema as SQLAlchemy Core tables: the one definition of every table, column and constraint.

Designed for the whole product so that later work only adds Alembic revisions: stars and their identifiers,
provenance (literature catalogs and observing nights, with their files), measurements, Serkowski fits with
their band predictions (history kept, one current fit per star), HONIR instrument constants, calibrator sets,
saved selections, Gaia neighbours, saved budget runs and plans, and the service's accounts and jobs.

The ORM classes of :mod:`polstd.db.models` are mapped onto these tables.  Read paths that only list rows use
the tables directly, so that a command such as ``polstd sets`` does not load the ORM (issue 11: start-up).

Units: polarization in percent, angles in degrees (PA east of north), wavelengths in nm, coordinates ICRS
degrees.
"""

from __future__ import annotations

import datetime as dt

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    Column,
    Date,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
    TypeDecorator,
    UniqueConstraint,
    text,
)

from polstd.names import MAX_NAME_LENGTH

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

#: Every table, with the naming convention Alembic relies on.
metadata = MetaData(naming_convention=NAMING_CONVENTION)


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


stars = Table(
    "stars",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(MAX_NAME_LENGTH), nullable=False, unique=True, comment="canonical name"),
    Column("ra_deg", Float, nullable=False, comment="ICRS right ascension, deg"),
    Column("dec_deg", Float, nullable=False, comment="ICRS declination, deg"),
    Column("ecl_lat_deg", Float, comment="ecliptic latitude, deg"),
    Column("gaia_source_id", BigInteger, unique=True, comment="Gaia DR3 source_id"),
    Column("gaia_g", Float, comment="Gaia G, mag"),
    Column("bp_rp", Float, comment="Gaia BP-RP, mag"),
    Column("ruwe", Float),
    Column("parallax_mas", Float),
    Column("parallax_err_mas", Float),
    Column("distance_pc", Float),
    Column("v_mag", Float, comment="V, mag"),
    Column("object_type", String(64), comment="SIMBAD-style object type"),
    Column("spectral_type", String(64)),
    Column("position_epoch", Float, comment="epoch of the position, Julian year"),
    Column("position_precision_arcsec", Float, comment="position uncertainty, arcsec"),
    Column("pmra_mas_yr", Float, comment="proper motion in RA (× cos δ), mas/yr"),
    Column("pmdec_mas_yr", Float, comment="proper motion in Dec, mas/yr"),
    Column("position_source", String(64), comment="catalog | Gaia DR3 | SIMBAD"),
    Column(
        "flags",
        String(256),
        nullable=False,
        default="",
        server_default="",
        comment="comma-separated flags (e.g. variable)",
    ),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column("updated_at", UTCDateTime(), nullable=False, index=True, default=utcnow, onupdate=utcnow),
)

identifiers = Table(
    "identifiers",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("star_id", ForeignKey("stars.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("name", String(MAX_NAME_LENGTH), nullable=False, comment="as written by the source"),
    Column("normalized", String(128), nullable=False, unique=True),
)

sources = Table(
    "sources",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("kind", String(16), nullable=False),
    Column("name", String(MAX_NAME_LENGTH), nullable=False, unique=True),
    Column("reference", Text, comment="citation"),
    Column("bibcode", String(32)),
    Column("instrument", String(64)),
    Column("telescope", String(64)),
    Column("site", String(64)),
    Column("night_date", Date, comment="local date at the start of the night"),
    Column("constants_version", String(32)),
    Column("meta", JSON),
    Column("ingested_at", UTCDateTime(), nullable=False, default=utcnow),
    CheckConstraint("kind IN ('literature', 'night', 'builtin', 'user')", name="kind"),
)

source_files = Table(
    "source_files",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("source_id", ForeignKey("sources.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("file_name", String(512), nullable=False),
    Column("sha256", String(64), nullable=False, unique=True),
)

measurements = Table(
    "measurements",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("star_id", ForeignKey("stars.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("source_id", ForeignKey("sources.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("filter_name", String(48), nullable=False, comment="filter or band name"),
    Column("wavelength_nm", Float, comment="effective or monochromatic wavelength"),
    Column("q", Float, comment="percent"),
    Column("u", Float, comment="percent"),
    Column("q_err", Float),
    Column("u_err", Float),
    Column("p", Float, comment="percent"),
    Column("p_err", Float),
    Column("pa", Float, comment="deg east of north, [0, 180)"),
    Column("pa_err", Float),
    Column("epoch", UTCDateTime()),
    Column("set_number", Integer),
    Column("kind", String(16), nullable=False, default="single"),
    Column("original_reference", String(128), comment="paper the value comes from"),
    Column("constants_version", String(32)),
    Column("flags", String(256), nullable=False, default="", comment="comma-separated flags"),
    CheckConstraint("kind IN ('single', 'set', 'combined')", name="kind"),
    Index("ix_measurements_star_filter", "star_id", "filter_name"),
)

fits = Table(
    "fits",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("star_id", ForeignKey("stars.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("source_id", ForeignKey("sources.id", ondelete="SET NULL"), index=True),
    Column("method", String(16), nullable=False, default="serkowski"),
    Column("is_current", Boolean, nullable=False, default=False),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column(
        "status",
        String(24),
        nullable=False,
        comment="ok | lambda_max_fixed | underdetermined | failed | published",
    ),
    Column("reason", Text),
    Column("k_mode", String(16), comment="1.15 | wilking | whittet | free"),
    Column("p_max", Float),
    Column("p_max_err", Float),
    Column("lambda_max_nm", Float),
    Column("lambda_max_err_nm", Float),
    Column("k", Float),
    Column("k_err", Float),
    Column("pa", Float),
    Column("pa_err", Float),
    Column("q_max", Float),
    Column("u_max", Float),
    Column("chi2_red", Float),
    Column("inflation", Float),
    Column("n_meas", Integer),
    Column("spectrum", String(128), comment="stellar spectrum used in band averages"),
    Column("teff_k", Float),
    Column("covariance", JSON),
    Column("code_version", String(64)),
    Column(
        "flags",
        String(256),
        nullable=False,
        default="",
        server_default="",
        comment="comma-separated flags (poor_fit, variable, lambda_max_prior)",
    ),
    Column(
        "provenance",
        JSON,
        comment="what the fit was made from: measurement ids, sources, constants versions, prior",
    ),
    CheckConstraint("method IN ('serkowski', 'published')", name="method"),
    Index(
        "uq_fits_current_star",
        "star_id",
        unique=True,
        sqlite_where=text("is_current"),
        postgresql_where=text("is_current"),
    ),
)

band_predictions = Table(
    "band_predictions",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("fit_id", ForeignKey("fits.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("band", String(16), nullable=False, comment="CGI band '1'..'4'"),
    Column("p", Float, nullable=False),
    Column("p_err", Float, nullable=False),
    Column("p_err_cov", Float, comment="σp from the full covariance"),
    Column("pa", Float, nullable=False),
    Column("pa_err", Float, nullable=False),
    Column("q", Float),
    Column("u", Float),
    UniqueConstraint("fit_id", "band"),
)

honir_constants = Table(
    "honir_constants",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("version", String(32), nullable=False),
    Column("band", String(8), nullable=False),
    Column("efficiency", Float, nullable=False, comment="polarization efficiency (fraction)"),
    Column("q_inst", Float, nullable=False, comment="instrumental q, percent"),
    Column("u_inst", Float, nullable=False, comment="instrumental u, percent"),
    Column("pa_zero_deg", Float, nullable=False, comment="position-angle zero point, deg"),
    Column("note", Text),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    UniqueConstraint("version", "band"),
)

calibrator_sets = Table(
    "calibrator_sets",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(MAX_NAME_LENGTH), nullable=False, unique=True),
    Column("scenario", String(16), nullable=False),
    Column("band", String(16), comment="band the set was chosen for; NULL = any"),
    Column("description", Text),
    Column("builtin", Boolean, nullable=False, default=False),
    Column("calibrator_noise_pct", Float, comment="default photometric noise, %"),
    Column("dither", Boolean, nullable=False, default=True, comment="dithered observations by default"),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column(
        "watched",
        Boolean,
        nullable=False,
        default=False,
        server_default=text("false"),
        comment="re-run its saved budgets when a fit moves",
    ),
    CheckConstraint("scenario IN ('fpm', 'nd', 'reference')", name="scenario"),
)

calibrator_set_members = Table(
    "calibrator_set_members",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("set_id", ForeignKey("calibrator_sets.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("position", Integer, nullable=False, comment="1 = weak, 2-3 = polarized"),
    Column("role", String(16), nullable=False),
    Column("star_id", ForeignKey("stars.id", ondelete="RESTRICT"), index=True),
    Column("label", String(128)),
    Column("p_pct", Float),
    Column("p_err_pct", Float),
    Column("pa_deg", Float),
    Column("pa_err_deg", Float),
    UniqueConstraint("set_id", "position"),
    CheckConstraint(
        "star_id IS NOT NULL OR (label IS NOT NULL AND p_pct IS NOT NULL AND p_err_pct IS NOT NULL AND pa_deg IS NOT NULL AND pa_err_deg IS NOT NULL)",
        name="star_or_values",
    ),
    CheckConstraint("role IN ('weak', 'polarized')", name="role"),
)

selections = Table(
    "selections",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(MAX_NAME_LENGTH), nullable=False, unique=True),
    Column("criteria", JSON, nullable=False),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
)

selection_members = Table(
    "selection_members",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("selection_id", ForeignKey("selections.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("star_id", ForeignKey("stars.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("sample", String(16)),
    Column("pol_class", String(16)),
    UniqueConstraint("selection_id", "star_id"),
)

gaia_neighbours = Table(
    "gaia_neighbours",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("star_id", ForeignKey("stars.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("source_id", BigInteger, nullable=False),
    Column("separation_arcsec", Float, nullable=False),
    Column("g_mag", Float),
    UniqueConstraint("star_id", "source_id"),
)

budget_runs = Table(
    "budget_runs",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column("set_name", String(64), nullable=False, index=True),
    Column("band", String(16), nullable=False),
    Column("seed", BigInteger, nullable=False),
    Column("realizations", BigInteger, nullable=False),
    Column("code_version", String(64), nullable=False),
    Column("config", JSON, nullable=False),
    Column("results", JSON, nullable=False),
)

instrument_conventions = Table(
    "instrument_conventions",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("version", String(64), nullable=False, unique=True),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column("sign", String(16), nullable=False),
    Column("axis_offset_deg", Float, nullable=False),
    Column("description", Text, nullable=False),
    Column("sources", JSON, nullable=False),
)

plans = Table(
    "plans",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(MAX_NAME_LENGTH), nullable=False, unique=True),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column("set_name", String(MAX_NAME_LENGTH), nullable=False, index=True),
    Column("band", String(16), nullable=False),
    Column("objective", String(32), nullable=False),
    Column("convention_version", String(64), nullable=False),
    Column("code_version", String(64), nullable=False),
    Column("member_rolls", JSON, nullable=False),
    Column("plan", JSON, nullable=False),
)

simbad_objects = Table(
    "simbad_objects",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("query", String(128), nullable=False, unique=True, comment="the name asked, normalized"),
    Column("found", Boolean, nullable=False),
    Column("main_id", String(128)),
    Column("ra_deg", Float, comment="ICRS, epoch J2000"),
    Column("dec_deg", Float),
    Column("coo_err_arcsec", Float, comment="position error (major axis), arcsec"),
    Column("pmra_mas_yr", Float),
    Column("pmdec_mas_yr", Float),
    Column("parallax_mas", Float),
    Column("v_mag", Float),
    Column("spectral_type", String(64)),
    Column("object_type", String(64)),
    Column("identifiers", JSON, comment="every SIMBAD identifier"),
    Column("fetched_at", UTCDateTime(), nullable=False, default=utcnow),
)

users = Table(
    "users",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(MAX_NAME_LENGTH), nullable=False, unique=True),
    Column("role", String(16), nullable=False),
    Column("password_hash", Text, comment="scrypt; None: tokens only"),
    Column("disabled", Boolean, nullable=False, default=False),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    CheckConstraint("role IN ('observer', 'admin')", name="role"),
)

api_tokens = Table(
    "api_tokens",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("user_id", ForeignKey("users.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("token_hash", String(64), nullable=False, unique=True),
    Column("label", String(MAX_NAME_LENGTH)),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column("revoked_at", UTCDateTime()),
)

web_sessions = Table(
    "web_sessions",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("user_id", ForeignKey("users.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("token_hash", String(64), nullable=False, unique=True),
    Column("csrf_token", String(64), nullable=False),
    Column("created_at", UTCDateTime(), nullable=False, default=utcnow),
    Column("expires_at", UTCDateTime(), nullable=False),
)

jobs = Table(
    "jobs",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("kind", String(32), nullable=False),
    Column("state", String(16), nullable=False, index=True),
    Column("progress", Float, nullable=False, default=0.0, comment="0-1"),
    Column("owner", String(MAX_NAME_LENGTH), comment="user name; None: anonymous"),
    Column("submitted_at", UTCDateTime(), nullable=False, default=utcnow),
    Column("started_at", UTCDateTime()),
    Column("finished_at", UTCDateTime()),
    Column("heartbeat_at", UTCDateTime(), comment="the runner's last sign"),
    Column("runner", String(64), comment="the server process that claimed it"),
    Column("cancel_requested", Boolean, nullable=False, default=False),
    Column("error", Text),
    Column("request", JSON, nullable=False),
    Column("result", JSON),
    CheckConstraint("state IN ('queued', 'running', 'done', 'failed', 'cancelled')", name="state"),
)

job_files = Table(
    "job_files",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("job_id", ForeignKey("jobs.id", ondelete="CASCADE"), nullable=False, index=True),
    Column("name", String(MAX_NAME_LENGTH), nullable=False),
    Column("content", LargeBinary, nullable=False),
)

audit_log = Table(
    "audit_log",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("at", UTCDateTime(), nullable=False, index=True, default=utcnow),
    Column("user_name", String(MAX_NAME_LENGTH)),
    Column("action", String(32), nullable=False),
    Column("object", String(512), nullable=False),
    Column("details", JSON),
)
