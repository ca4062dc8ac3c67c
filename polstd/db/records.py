"""What the repositories return: frozen, named records of the catalog's rows (no SQLAlchemy here).

Units as in the schema: polarization in percent, angles in degrees, wavelengths
in nm, coordinates ICRS degrees, times aware UTC datetimes.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class StarRecord:
    """A star with its identifiers (as written by their sources)."""

    id: int
    name: str
    ra_deg: float
    dec_deg: float
    ecl_lat_deg: float | None = None
    gaia_source_id: int | None = None
    gaia_g: float | None = None
    bp_rp: float | None = None
    ruwe: float | None = None
    parallax_mas: float | None = None
    parallax_err_mas: float | None = None
    distance_pc: float | None = None
    v_mag: float | None = None
    object_type: str | None = None
    spectral_type: str | None = None
    position_epoch: float | None = None
    position_precision_arcsec: float | None = None
    pmra_mas_yr: float | None = None
    pmdec_mas_yr: float | None = None
    position_source: str | None = None
    flags: str = ""
    identifiers: tuple[str, ...] = ()


@dataclass(frozen=True)
class SourceFileRecord:
    """A file a source was ingested from."""

    file_name: str
    sha256: str


@dataclass(frozen=True)
class SourceRecord:
    """A source of measurements: a literature catalog, an observing night, built-in data, a user file."""

    id: int
    kind: str
    name: str
    reference: str | None = None
    bibcode: str | None = None
    instrument: str | None = None
    telescope: str | None = None
    site: str | None = None
    night_date: dt.date | None = None
    constants_version: str | None = None
    meta: dict[str, Any] | None = None
    ingested_at: dt.datetime | None = None
    files: tuple[SourceFileRecord, ...] = ()


@dataclass(frozen=True)
class MeasurementRecord:
    """A stored measurement (percent, degrees) with the names of its star and source (and the source's
    night, when it is an ingested HONIR night)."""

    id: int
    star_id: int
    source_id: int
    filter_name: str
    wavelength_nm: float | None
    q: float | None
    u: float | None
    q_err: float | None
    u_err: float | None
    p: float | None
    p_err: float | None
    pa: float | None
    pa_err: float | None
    epoch: dt.datetime | None
    set_number: int | None
    kind: str
    original_reference: str | None
    constants_version: str | None
    flags: str
    star_name: str | None = None
    source_name: str | None = None
    night_date: dt.date | None = None


@dataclass(frozen=True)
class PredictionRecord:
    """A fit's prediction in one CGI band (percent, degrees)."""

    band: str
    p: float
    p_err: float
    p_err_cov: float | None
    pa: float
    pa_err: float
    q: float | None = None
    u: float | None = None


@dataclass(frozen=True)
class FitRecord:
    """A Serkowski fit or a published prediction, with its band predictions."""

    id: int
    star_id: int
    method: str
    is_current: bool
    status: str
    reason: str | None
    k_mode: str | None
    p_max: float | None
    p_max_err: float | None
    lambda_max_nm: float | None
    lambda_max_err_nm: float | None
    k: float | None
    k_err: float | None
    pa: float | None
    pa_err: float | None
    q_max: float | None
    u_max: float | None
    chi2_red: float | None
    inflation: float | None
    n_meas: int | None
    spectrum: str | None
    teff_k: float | None
    code_version: str | None
    created_at: dt.datetime | None
    source_id: int | None = None
    flags: str = ""
    provenance: dict[str, Any] | None = None
    source_name: str | None = None
    predictions: tuple[PredictionRecord, ...] = ()

    @property
    def flag_list(self) -> list[str]:
        return [f for f in (self.flags or "").split(",") if f]

    def prediction(self, band: str) -> PredictionRecord | None:
        return next((p for p in self.predictions if p.band == band), None)


@dataclass(frozen=True)
class BandValue:
    """A star's value in a band as the sets see it: the prediction, and the fit it comes from."""

    p: float
    p_err: float
    pa: float
    pa_err: float
    method: str
    fit_id: int
    source_name: str | None = None


@dataclass(frozen=True)
class MemberRecord:
    """A member of a calibrator set: a catalog star, or fixed reference values."""

    position: int
    role: str
    star_id: int | None
    star_name: str | None
    label: str | None = None
    p_pct: float | None = None
    p_err_pct: float | None = None
    pa_deg: float | None = None
    pa_err_deg: float | None = None
    ra_deg: float | None = None
    dec_deg: float | None = None

    @property
    def name(self) -> str:
        return self.star_name if self.star_name is not None else str(self.label)


@dataclass(frozen=True)
class CalibratorSetRecord:
    """A calibrator set with its members (weak first)."""

    id: int
    name: str
    scenario: str
    band: str | None
    description: str | None
    builtin: bool
    calibrator_noise_pct: float | None
    dither: bool
    created_at: dt.datetime | None
    members: tuple[MemberRecord, ...] = ()
    watched: bool = False


@dataclass(frozen=True)
class ConventionRecord:
    """A version of the instrument (roll) convention."""

    version: str
    created_at: dt.datetime
    sign: str
    axis_offset_deg: float
    description: str
    sources: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        from polstd.times import iso_utc

        return {**self.__dict__, "created_at": iso_utc(self.created_at)}

    def summary(self) -> dict[str, Any]:
        """What every roll, plan, budget and export states: the version, the sign, the axis offset."""
        return {"version": self.version, "sign": self.sign, "axis_offset_deg": self.axis_offset_deg}


@dataclass(frozen=True)
class PlanRecord:
    """A saved plan."""

    id: int
    name: str
    created_at: dt.datetime
    set_name: str
    band: str
    objective: str
    convention_version: str
    code_version: str
    member_rolls: list[list[float]]
    plan: dict[str, Any]


@dataclass(frozen=True)
class BudgetRunRecord:
    """A saved budget run."""

    id: int
    created_at: dt.datetime
    set_name: str
    band: str
    seed: int
    realizations: int
    code_version: str
    config: dict[str, Any]
    results: dict[str, Any]


@dataclass(frozen=True)
class HonirConstantsRecord:
    """One band of a HONIR constants version."""

    version: str
    band: str
    efficiency: float
    q_inst: float
    u_inst: float
    pa_zero_deg: float
    note: str | None
    created_at: dt.datetime | None


@dataclass(frozen=True)
class MatcherSnapshot:
    """What the star matcher needs of the catalog."""

    identifiers: dict[str, int]
    gaia: dict[int, int]
    star_ids: list[int]
    ra: list[float]
    dec: list[float]


@dataclass(frozen=True)
class SelectionStar:
    """A star as the selection sees it."""

    id: int
    name: str
    ra_deg: float
    dec_deg: float
    ecl_lat_deg: float | None
    gaia_g: float | None
    v_mag: float | None
    bp_rp: float | None
    ruwe: float | None
    gaia_source_id: int | None
    object_type: str | None = None


@dataclass(frozen=True)
class SelectionMeasurement:
    """A measured p as the selection sees it."""

    star_id: int
    p: float | None
    p_err: float | None
    original_reference: str | None
    source_id: int


@dataclass(frozen=True)
class NeighbourRecord:
    """A Gaia neighbour of a star."""

    star_id: int
    source_id: int
    separation_arcsec: float
    g_mag: float | None


@dataclass(frozen=True)
class SelectionInputs:
    """Everything the selection funnel reads, in whole-table queries."""

    stars: list[SelectionStar]
    measurements: list[SelectionMeasurement]
    band1_predictions: dict[int, float]
    neighbours: list[NeighbourRecord] = field(default_factory=list)
    current_fit_flags: dict[int, str] = field(default_factory=dict)


@dataclass(frozen=True)
class UserRecord:
    """An account of the service (never its password hash)."""

    id: int
    name: str
    role: str
    disabled: bool
    created_at: dt.datetime
    has_password: bool = False


@dataclass(frozen=True)
class WebSessionRecord:
    """A signed-in browser: its user and the CSRF token its forms must carry."""

    user: UserRecord
    csrf_token: str
    expires_at: dt.datetime


@dataclass(frozen=True)
class JobRecord:
    """A job of the service."""

    id: int
    kind: str
    state: str
    progress: float
    owner: str | None
    submitted_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    heartbeat_at: dt.datetime | None
    runner: str | None
    cancel_requested: bool
    error: str | None
    request: dict[str, Any]
    result: dict[str, Any] | None


@dataclass(frozen=True)
class AuditRecord:
    """One line of the audit log."""

    id: int
    at: dt.datetime
    user_name: str | None
    action: str
    object: str
    details: dict[str, Any] | None
