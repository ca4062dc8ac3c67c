"""The LPF error budget without a database: from three calibrator values, or from a full
:class:`~polstd.budget.inputs.BudgetInputs`."""

from __future__ import annotations

from collections.abc import Sequence

from polstd.api.results import BudgetResult
from polstd.budget.calibrator_values import MemberValue, SetValues, ValueMode
from polstd.budget.configuration import DEFAULT_SEED, BudgetRequest, configure_budget
from polstd.budget.engine import DEFAULT_CHUNK
from polstd.budget.engine import run_budget as run_engine
from polstd.budget.inputs import BudgetInputs, Calibrator
from polstd.budget.report import inputs_report, run_prepared_budget
from polstd.errors import InputError


def _given_set(
    calibrators: Sequence[Calibrator],
    band: int,
    *,
    name: str,
    scenario: str,
    dither: bool,
    calibrator_noise_pct: float | None,
) -> SetValues:
    if len(calibrators) != 3 or not all(isinstance(c, Calibrator) for c in calibrators):
        raise InputError("give three Calibrator values, the weak star first", field="calibrators")
    members = tuple(MemberValue(c, "given") for c in calibrators)
    return SetValues(
        name, scenario, str(band), None, calibrator_noise_pct, dither, members, ValueMode("current")
    )


def run_budget(
    calibrators: BudgetInputs | Sequence[Calibrator],
    band: int = 1,
    n: int = 100_000,
    seed: int = DEFAULT_SEED,
    *,
    name: str = "given",
    scenario: str = "fpm",
    dither: bool = True,
    calibrator_noise_pct: float | None = None,
    progress=None,
    **options,
) -> BudgetResult:
    """The Monte Carlo LPF error budget, no database involved.

    Parameters
    ----------
    calibrators
        Three :class:`Calibrator` values (weak star first; percent and degrees), configured exactly as
        ``polstd budget`` configures a set (rolls, PSF, noise defaults; ``options`` are the names of the
        budget JSON's ``config``: ``target_p_pct``, ``target_pa_deg``, ``flat_pct``, ``cti_pct``,
        ``noise_cal_pct``, ``nominal_roll_deg``, ``mueller`` ...) — or a complete :class:`BudgetInputs`,
        run as it is (``band`` then only labels the result).
    band
        CGI band (1-4).
    n, seed
        Realizations per run and the seed: the same seed gives the same numbers.
    """
    if isinstance(calibrators, BudgetInputs):
        if options:
            raise InputError(
                f"options {sorted(options)} apply to calibrators, not to BudgetInputs", field="options"
            )
        return BudgetResult(
            inputs_report(run_engine(calibrators, n, seed, chunk_size=DEFAULT_CHUNK, progress=progress), band)
        )
    set_values = _given_set(
        calibrators,
        band,
        name=name,
        scenario=scenario,
        dither=dither,
        calibrator_noise_pct=calibrator_noise_pct,
    )
    prepared = configure_budget(
        BudgetRequest(set_name=name, band=band, realizations=n, seed=seed, **options), set_values
    )
    return BudgetResult(run_prepared_budget(prepared, progress))
