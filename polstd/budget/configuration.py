"""From what a user asks for to validated :class:`~polstd.budget.inputs.BudgetInputs` (no database).

A :class:`BudgetRequest` holds the options of ``polstd budget`` (percent and
degrees; None means "the default").  :func:`configure_budget` combines it with
the calibrator set resolved for the band (:class:`SetValues`) and, when the
members are observed on their own dates, their rolls: it chooses the rolls,
converts SNRs to noise fractions with the PSF's enclosed-flux fraction, picks
the Mueller matrix, checks the geometry and returns a :class:`PreparedBudget`
that runs without the database.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from polstd.budget.calibrator_values import SetValues
from polstd.budget.geometry import (
    ROLL_SIGNS,
    RollChoice,
    check_geometry,
    choose_nominal_roll,
    fixed_rolls,
    with_sign,
)
from polstd.budget.inputs import (
    BudgetInputs,
    BudgetLimits,
    parse_detector_response,
    reconstruction_p_frac,
    validate_realizations,
    window_groups,
)
from polstd.budget.psf import DitherPattern, enclosed_flux_fraction, lambda_over_d_arcsec
from polstd.budget.targets import TargetGrid, parse_target_p, parse_target_pa
from polstd.errors import InputError
from polstd.observing.roman import ROLL_HALF_RANGE_DEG
from polstd.polarimetry.mueller import resolve_mueller
from polstd.polarimetry.passbands import cgi_band

DEFAULT_SEED = 2026
DEFAULT_REALIZATIONS = 100_000
DEFAULT_NOISE_CAL_PCT = 0.33
DEFAULT_NOISE_TARGET_PCT = 1.0
#: The observations at the two ends of Roman's allowed roll range about the nominal roll.
DEFAULT_ROLL_OFFSETS_DEG = (-ROLL_HALF_RANGE_DEG, ROLL_HALF_RANGE_DEG)
#: The random stream of the dither's position errors (apart from the Monte Carlo's streams).
F_ENC_STREAM = 900


@dataclass(frozen=True, kw_only=True)
class BudgetRequest:
    """What the user asked for (percent, degrees); None means 'the default'.

    ``noise_*_pct`` and ``snr_*`` are alternatives: a per-channel noise
    fraction, or the photon-noise SNR of a channel's total flux, converted
    with the aperture's enclosed-flux fraction as ``SNR_ap = sqrt(f_enc) SNR``.
    """

    set_name: str
    band: int | str
    realizations: int = DEFAULT_REALIZATIONS
    seed: int = DEFAULT_SEED
    #: The target LPF (%), or several (a grid: see :mod:`polstd.budget.targets`).
    target_p_pct: float | str | tuple[float, ...] = 20.0
    #: The target PA (°), several, or ``"all"`` (12 PAs over 0-165°).
    target_pa_deg: float | str | tuple[float, ...] = 30.0
    flat_pct: float = 0.5
    cti_pct: float = 1.0
    noise_target_pct: float | None = None
    #: One value for the three calibrators, or one each (weak first).
    noise_cal_pct: float | tuple[float, float, float] | None = None
    snr_cal: float | None = None
    #: Seconds of frames per prism and roll, one value or one per member: the noise from the exposure model.
    exposure_s: float | tuple[float, float, float] | None = None
    snr_target: float | None = None
    dither: bool | None = None
    f_enc: float | None = None
    nominal_roll_deg: float | None = None
    roll_offsets_deg: tuple[float, ...] = DEFAULT_ROLL_OFFSETS_DEG
    mueller: str = "model"
    weak_as_measured: bool = False
    #: qu | paper: how the weak star's catalog errors are drawn (BudgetInputs.weak_draw).
    weak_draw: str = "qu"
    #: shared | per-visit | window:DAYS: the calibrators' detector response (BudgetInputs.detector_response;
    #: a window groups the members whose visits lie within DAYS of each other).
    detector_response: str = "shared"
    target_detector_per_roll: bool = True
    member_dates: tuple[str, ...] | None = None
    member_rolls_deg: tuple[tuple[float, ...], ...] | None = None
    axis_offset_deg: float = 0.0
    #: Which calibrator values: published | current | fit:ID | fit:ID1,ID2,ID3 (None: the set's default).
    values: str | None = None
    #: The roll's sign in θ' = θ ∓ PA_APER: ``minus`` (polstd) or ``plus`` (corgidrp's calibration step).
    sign: str = "minus"
    #: How M is estimated: ``full`` (3x3) or ``corgidrp`` (six elements, M01 = M02 = 0).
    reconstruction: str = "full"
    #: A saved plan whose member rolls to use (a name, or ``latest`` for this set and band).
    plan: str | None = None
    #: auto | common | member (:data:`polstd.budget.geometry.GEOMETRIES`): one nominal roll for every member,
    #: or each member on the date whose nominal roll best puts it on its axis; auto: common when that roll
    #: meets the paper's rule, else per member. Dates, rolls or a plan given decide instead.
    geometry: str = "auto"


@dataclass(frozen=True)
class PreparedBudget:
    """A validated budget configuration, ready to run without the database."""

    request: BudgetRequest
    set_values: SetValues
    inputs: BudgetInputs
    rolls: RollChoice
    mueller_description: str
    dither: bool
    f_enc: float
    f_enc_source: str
    lambda_over_d_arcsec: float
    noise_origin: dict[str, str] = field(default_factory=dict)
    #: The simulated targets (one point: the single-target budget; ``inputs`` holds the first point).
    targets: TargetGrid | None = None
    #: The instrument convention of the catalog (version, sign, axis offset), and the saved plan used.
    convention: dict[str, Any] | None = None
    plan: dict[str, Any] | None = None
    #: How the rolls were decided: ``{"kind": "common" | "member" | "given", ...}`` (see
    #: :func:`polstd.services.budget_runs.prepare_budget`).
    geometry: dict[str, Any] | None = None

    @property
    def engine_inputs(self) -> BudgetInputs:
        """The inputs under the request's roll sign (the rolls negated under ``plus``)."""
        return with_sign(self.inputs, self.request.sign)

    @property
    def target_grid(self) -> TargetGrid:
        return self.targets or TargetGrid((self.inputs.target_p_pct,), (self.inputs.target_pa_deg,))


def parse_roll_offsets(text: str) -> tuple[float, ...]:
    """``"-15,15"`` → (-15.0, 15.0); InputError for anything malformed."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"expected comma-separated degrees such as -15,15, got {text!r}", field="roll_offsets_deg"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise InputError(f"expected finite comma-separated degrees, got {text!r}", field="roll_offsets_deg")
    if len(set(values)) != len(values):
        raise InputError(f"the roll offsets repeat a value: {text!r}", field="roll_offsets_deg")
    return values


def parse_member_rolls(text: str) -> tuple[tuple[float, ...], ...]:
    """``"a,b;c,d;e,f;g,h"``: a roll pair for each calibrator and then the target."""
    groups = str(text).split(";")
    if len(groups) != 4:
        raise InputError(
            f"give four roll lists separated by ';' (three calibrators, then the target), got {text!r}",
            field="member_rolls_deg",
        )
    return tuple(parse_roll_offsets(g) if g.strip() else () for g in groups)


def _noise_fraction(
    noise_pct: float | None,
    snr: float | None,
    f_enc: float,
    default: float,
    what: str,
) -> tuple[float, str]:
    if noise_pct is not None and snr is not None:
        raise InputError(f"give either noise_{what}_pct or snr_{what}, not both", field=f"snr_{what}")
    if snr is not None:
        if not (math.isfinite(snr) and snr > 0):
            raise InputError(f"must be a positive number, got {snr}", field=f"snr_{what}")
        value = 100.0 / (math.sqrt(f_enc) * snr)
        return value, f"SNR_total {snr:g} → SNR_ap = √f_enc·SNR = {math.sqrt(f_enc) * snr:.4g}"
    if noise_pct is not None:
        if not (math.isfinite(noise_pct) and noise_pct >= 0):
            raise InputError(f"must be a non-negative percentage, got {noise_pct}", field=f"noise_{what}_pct")
        return noise_pct, "given"
    return default, "default"


def enclosed_flux(request: BudgetRequest, dither: bool) -> tuple[float, str]:
    """f_enc given by the user, else from the Airy PSF (its dither errors seeded from the budget's seed)."""
    if request.f_enc is not None:
        if not (0 < request.f_enc <= 1):
            raise InputError(f"must be in (0, 1], got {request.f_enc}", field="f_enc")
        return float(request.f_enc), "given"
    rng = np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(request.seed, spawn_key=(F_ENC_STREAM,)))
    )
    f_enc = enclosed_flux_fraction(DitherPattern() if dither else None, rng=rng)
    source = (
        "Airy PSF, 3x3 dither (1 λ/D, 0.1 λ/D errors), 2 λ/D aperture"
        if dither
        else "Airy PSF, single pointing (0.1 λ/D error), 2 λ/D aperture"
    )
    return f_enc, source


def _one_or_three(text: str | None, field: str, what: str) -> float | tuple[float, float, float] | None:
    """One number for the three calibrators, or three (``a,b,c``, weak star first); None for None."""
    if text is None:
        return None
    try:
        values = tuple(float(p) for p in str(text).split(","))
    except ValueError:
        raise InputError(f"expected {what} or three (a,b,c), got {text!r}", field=field) from None
    if len(values) not in (1, 3):
        raise InputError(f"give one value or three (weak star first), got {len(values)}", field=field)
    return values[0] if len(values) == 1 else (values[0], values[1], values[2])


def parse_noise_cal(text: str | None) -> float | tuple[float, float, float] | None:
    """``--noise-cal``: one percentage for the three calibrators, or three (``a,b,c``, weak first)."""
    return _one_or_three(text, "noise_cal_pct", "a percentage")


def parse_exposures(text: str | None) -> float | tuple[float, float, float] | None:
    """``--exposure-s``: seconds for the three calibrators, or three (``a,b,c``, weak first)."""
    return _one_or_three(text, "exposure_s", "seconds")


def _member_noise(values: tuple[float, ...], snr: float | None) -> tuple[float, float, float]:
    if snr is not None:
        raise InputError("give either noise_cal_pct or snr_cal, not both", field="snr_cal")
    if len(values) != 3 or not all(math.isfinite(v) and v >= 0 for v in values):
        raise InputError(
            f"three non-negative percentages, weak star first, got {values}", field="noise_cal_pct"
        )
    return (float(values[0]), float(values[1]), float(values[2]))


def noise_levels(
    request: BudgetRequest,
    set_values: SetValues,
    f_enc: float,
    calibrator_noise: tuple[tuple[float, float, float], str] | None = None,
) -> tuple[tuple[float, float, float], float, dict[str, str]]:
    """Calibrator and target noise per channel (%) and where each comes from (``calibrator_noise``: the
    calibrators' from elsewhere, the exposure model, with its origin)."""
    default_cal = (
        set_values.calibrator_noise_pct
        if set_values.calibrator_noise_pct is not None
        else DEFAULT_NOISE_CAL_PCT
    )
    if calibrator_noise is not None:
        if request.noise_cal_pct is not None or request.snr_cal is not None:
            raise InputError(
                "give either --exposure-s or --noise-cal / --snr-cal, not both", field="exposure_s"
            )
        noise_cal, cal_origin = calibrator_noise
    elif isinstance(request.noise_cal_pct, tuple):
        noise_cal = _member_noise(request.noise_cal_pct, request.snr_cal)
        cal_origin = "given per member"
    else:
        one, cal_origin = _noise_fraction(request.noise_cal_pct, request.snr_cal, f_enc, default_cal, "cal")
        noise_cal = (one, one, one)
    noise_target, target_origin = _noise_fraction(
        request.noise_target_pct, request.snr_target, f_enc, DEFAULT_NOISE_TARGET_PCT, "target"
    )
    if set_values.calibrator_noise_pct is not None and cal_origin == "default":
        cal_origin = f"set {set_values.name} default"
    return noise_cal, noise_target, {"calibrators": cal_origin, "target": target_origin}


def choose_rolls(
    request: BudgetRequest,
    set_values: SetValues,
    mueller: np.ndarray,
    member_rolls: tuple[tuple[float, ...], ...] | None,
    member_rolls_criterion: str | None,
) -> tuple[RollChoice, list]:
    """The roll choice and, per roll index, the rolls of the three calibrators (scalar when shared)."""
    calibrators = set_values.calibrators
    p_x = reconstruction_p_frac(calibrators, request.weak_as_measured)
    pa = np.array([c.pa_deg for c in calibrators])
    polarized = [c.role == "polarized" for c in calibrators]
    if member_rolls is not None:
        if any(len(r) != len(member_rolls[0]) for r in member_rolls):
            raise InputError("every member needs the same number of rolls", field="member_rolls_deg")
        rolls = RollChoice(
            nominal_deg=float("nan"),
            rolls_deg=tuple(member_rolls[3]),
            criterion=member_rolls_criterion or "member rolls given by the user",
            alignment_cost_deg2=float("nan"),
        )
        return rolls, [np.array([member_rolls[k][r] for k in range(3)]) for r in range(len(member_rolls[3]))]
    if request.nominal_roll_deg is None:
        rolls = choose_nominal_roll(p_x, pa, polarized, request.roll_offsets_deg, mueller)
    else:
        if not math.isfinite(request.nominal_roll_deg):
            raise InputError(f"must be a number, got {request.nominal_roll_deg}", field="nominal_roll_deg")
        rolls = fixed_rolls(request.nominal_roll_deg, request.roll_offsets_deg, p_x, pa, polarized)
    return rolls, list(rolls.rolls_deg)


def check_budget_size(
    realizations, target_p_pct, target_pa_deg, limits: BudgetLimits | None = None
) -> TargetGrid:
    """The target grid, after InputError (before any work) when the realizations or the target points are
    beyond ``limits`` (default :class:`~polstd.budget.inputs.BudgetLimits`).

    Parameters
    ----------
    realizations
        N per run, as asked.
    target_p_pct, target_pa_deg
        The target LPFs and PAs, as asked (a number, a list, ``A,B,...`` or ``all``).
    limits
        The bounds.

    Returns
    -------
    TargetGrid
        The targets.
    """
    n = validate_realizations(realizations)
    targets = TargetGrid(parse_target_p(target_p_pct), parse_target_pa(target_pa_deg))
    (limits or BudgetLimits()).check(n, len(targets.points))
    return targets


def configure_budget(
    request: BudgetRequest,
    set_values: SetValues,
    *,
    member_rolls: tuple[tuple[float, ...], ...] | None = None,
    member_rolls_criterion: str | None = None,
    limits: BudgetLimits | None = None,
    calibrator_noise: tuple[tuple[float, float, float], str] | None = None,
    visit_dates: tuple | None = None,
) -> PreparedBudget:
    """Validate every input and choose what the request leaves open; nothing is run.

    ``member_rolls`` are the per-member rolls (three calibrators, then the target) when the members are
    observed on dates of their own (resolved by the caller from ``request.member_dates``), or the
    request's own ``member_rolls_deg``. ``limits``: the largest budget allowed (default
    :class:`~polstd.budget.inputs.BudgetLimits`), checked before anything else is computed.
    ``calibrator_noise``: the calibrators' noise (%) and its origin when the exposure model gives it.
    ``visit_dates``: the calibrators' visit dates, for a ``window:DAYS`` detector response (without them the
    members share one roll's response, as in one common roll).
    """
    targets = check_budget_size(request.realizations, request.target_p_pct, request.target_pa_deg, limits)
    band = cgi_band(request.band)
    if request.member_dates is not None and request.member_rolls_deg is not None:
        raise InputError("give either member dates or member rolls, not both", field="member_rolls_deg")
    if member_rolls is None:
        member_rolls = request.member_rolls_deg
    if request.sign not in ROLL_SIGNS:
        raise InputError(f"choose minus or plus, got {request.sign!r}", field="sign")
    mueller = resolve_mueller(request.mueller, band.name)
    dither = set_values.dither if request.dither is None else request.dither
    f_enc, f_enc_source = enclosed_flux(request, dither)
    noise_cal, noise_target, noise_origin = noise_levels(request, set_values, f_enc, calibrator_noise)
    rolls, roll_sets = choose_rolls(request, set_values, mueller.matrix, member_rolls, member_rolls_criterion)
    response, window_days = parse_detector_response(request.detector_response)
    groups = None
    if response == "window":
        groups = (
            (0, 0, 0) if visit_dates is None else window_groups(visit_dates[:3], float(window_days or 0.0))
        )
    calibrators = set_values.calibrators
    check_geometry(
        reconstruction_p_frac(calibrators, request.weak_as_measured),
        np.array([c.pa_deg for c in calibrators]),
        roll_sets,
        [c.name for c in calibrators],
    )
    inputs = BudgetInputs(
        calibrators=calibrators,
        mueller=mueller.matrix,
        rolls_deg=rolls.rolls_deg,
        target_p_pct=targets.points[0][0],
        target_pa_deg=targets.points[0][1],
        flat_pct=request.flat_pct,
        cti_pct=request.cti_pct,
        noise_target_pct=noise_target,
        noise_cal_pct=noise_cal,
        weak_as_measured=request.weak_as_measured,
        weak_draw=request.weak_draw,
        detector_response=response,
        detector_groups=groups,
        detector_window_days=window_days,
        reconstruction=request.reconstruction,
        target_detector_per_roll=request.target_detector_per_roll,
        member_rolls_deg=None
        if member_rolls is None
        else tuple(tuple(float(x) for x in r) for r in member_rolls),
    )
    for p_pct, pa_deg in targets.points[1:]:  # every target checked now, not after the first runs
        replace(inputs, target_p_pct=p_pct, target_pa_deg=pa_deg)
    return PreparedBudget(
        request=request,
        set_values=set_values,
        inputs=inputs,
        rolls=rolls,
        mueller_description=mueller.description,
        dither=dither,
        f_enc=f_enc,
        f_enc_source=f_enc_source,
        lambda_over_d_arcsec=lambda_over_d_arcsec(band.center_nm),
        noise_origin=noise_origin,
        targets=targets,
    )
