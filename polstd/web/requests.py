"""The bodies the HTTP API accepts, as pydantic models: FastAPI validates a request against them when it
arrives (422 naming the field, before anything is queued), and the OpenAPI schema documents every field.

What depends on the catalog or on the server's limits (the set exists, the band has values, the
realizations are within ``polstd serve --max-realizations``) is checked by the use case when the job is
submitted, with the same 422.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

#: The absolute bounds of any body, whatever the server's limits (which are smaller by default).
MAX_REALIZATIONS = 100_000_000
MAX_LIST = 1_000

Realizations = Annotated[int, Field(ge=1, le=MAX_REALIZATIONS)]
Targets = float | Literal["all"] | Annotated[list[float], Field(min_length=1, max_length=MAX_LIST)] | str


class _Body(BaseModel):
    # Unknown keys are refused (a typo is a 422, not an option silently ignored), NaN and ±inf are not numbers,
    # and values are not coerced ("yes" is not true, "3000" not a count).
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class BudgetBody(_Body):
    """A budget job: ``polstd budget SET --band B ... --json``, its options by their names in the budget
    JSON's ``config``. Unset options take the command line's defaults."""

    set: str = Field(description="the calibrator set", min_length=1, max_length=128, examples=["fpm"])
    band: int | str = Field(description="the CGI band: 1 or 4 (2 and 3 where values exist)", examples=[1])
    realizations: Realizations | None = Field(None, description="N per run [100,000; the server caps it]")
    seed: int | None = Field(None, ge=0, le=2**63 - 1, description="random seed [2026]")
    target_p_pct: Targets | None = Field(None, description="target LPF(s), % [20]")
    target_pa_deg: Targets | None = Field(
        None, description="target PA(s), deg: a number, a list, 'A,B,...' or 'all' (12 over 0-165°) [30]"
    )
    flat_pct: float | None = Field(None, ge=0, le=100, description="flat-field error, % [0.5]")
    cti_pct: float | None = Field(None, ge=0, le=100, description="CTI error, % [1.0]")
    noise_target_pct: float | None = Field(None, ge=0, le=100, description="target noise per channel, %")
    noise_cal_pct: float | None = Field(None, ge=0, le=100, description="calibrators' noise per channel, %")
    snr_cal: float | None = Field(None, gt=0, description="calibrators' photon-noise SNR (instead of noise)")
    snr_target: float | None = Field(None, gt=0, description="target's photon-noise SNR (instead of noise)")
    dither: bool | None = Field(None, description="3×3 dither [the set's]")
    f_enc: float | None = Field(None, gt=0, le=1, description="aperture enclosed-flux fraction")
    nominal_roll_deg: float | None = Field(None, description="nominal roll, deg [chosen]")
    geometry: Literal["auto", "common", "member"] | None = Field(
        None, description="one common roll, or each member on its own date [auto: per member when needed]"
    )
    roll_offsets_deg: Annotated[list[float], Field(min_length=1, max_length=16)] | None = Field(
        None, description="roll offsets about the nominal roll, deg [±13]"
    )
    mueller: Literal["model", "identity"] | None = Field(None, description="the instrument's Mueller matrix")
    weak_as_measured: bool | None = Field(None, description="use the weak star's measured p, not 0")
    detector_response: Literal["shared", "per-visit"] | None = Field(
        None, description="the calibrators' detector response: shared at each roll or per visit [shared]"
    )
    weak_draw: Literal["qu", "paper"] | None = Field(
        None, description="the weak star's catalog errors: isotropic in (q, u), or p and θ as the paper [qu]"
    )
    target_detector_per_roll: bool | None = Field(None, description="the target's detector response per roll")
    member_dates: Annotated[list[str], Field(min_length=3, max_length=4)] | None = Field(
        None, description="each member's date, YYYY-MM-DD (three calibrators[, target])"
    )
    member_rolls_deg: (
        Annotated[list[Annotated[list[float], Field(min_length=1, max_length=16)]], Field(max_length=4)]
        | None
    ) = Field(None, description="each member's rolls, deg")
    axis_offset_deg: float | None = Field(None, description="CGI polarization axis offset, deg [0]")
    values: str | None = Field(
        None, max_length=256, description="published | current | fit:ID | fit:ID1,ID2,ID3"
    )
    sign: Literal["minus", "plus"] | None = Field(None, description="the roll's sign in θ' = θ ∓ PA_APER")
    reconstruction: Literal["full", "corgidrp"] | None = Field(None, description="how M is estimated")
    plan: str | None = Field(None, max_length=128, description="a saved plan's rolls (a name, or latest)")
    save: bool = Field(False, description="store the run as a budget run")


class SuggestBody(_Body):
    """A suggestion job: ``polstd set suggest --json``, its options by name."""

    scenario: Literal["fpm", "nd"] = Field(description="the observing scenario")
    band: int | str = Field(description="the CGI band")
    selection: str | None = Field(None, max_length=128, description="a saved selection [every star]")
    start: str | None = Field(None, max_length=32, description="first date, YYYY-MM-DD")
    end: str | None = Field(None, max_length=32, description="last date, YYYY-MM-DD")
    top: int | None = Field(None, ge=1, le=MAX_LIST, description="suggestions to show [10]")
    confirm: int | None = Field(None, ge=1, le=MAX_LIST, description="triplets confirmed by Monte Carlo [50]")
    realizations: Realizations | None = Field(None, description="N per run [20,000; the server caps it]")
    seed: int | None = Field(None, ge=0, le=2**63 - 1, description="random seed [2026]")
    max_triplets: int | None = Field(None, ge=1, description="refuse a larger pool [the server's cap]")
    common_date: bool | None = Field(None, description="rank by one common date and shared rolls")
    objective: str | None = Field(None, max_length=32, description="mean | worst | pa=DEG")
    sign: Literal["robust", "minus", "plus"] | None = Field(None, description="roll sign convention")
    target_p_pct: Targets | None = Field(None, description="target LPF(s), %")
    target_pa_deg: Targets | None = Field(None, description="target PA(s), deg, or 'all'")
    per_pair: int | None = Field(None, ge=0, le=MAX_LIST, description="confirmed triplets per polarized pair")
    detector_response: Literal["shared", "per-visit"] | None = Field(
        None, description="the calibrators' detector response the ranking is made under [shared]"
    )


class PlanBody(_Body):
    """A plan job: ``polstd plan SET --band B ... --json``; with ``goal_pp`` or ``time_budget_h`` the plan in
    observing time (each visit's exposure and the calibration's total)."""

    band: int | str = Field(description="the CGI band: 1 or 4")
    objective: str | None = Field(None, max_length=32, description="mean | worst | pa=DEG [mean]")
    sign: Literal["robust", "minus", "plus"] | None = Field(None, description="roll sign convention [robust]")
    realizations: Realizations | None = Field(None, description="N per confirmation run [20,000; capped]")
    screen_realizations: int | None = Field(None, ge=1, le=1_000_000, description="the screening's N [2,000]")
    seed: int | None = Field(None, ge=0, le=2**63 - 1, description="random seed [2026]")
    target_pa_deg: Targets | None = Field(None, description="target PAs, deg, or 'all' [all]")
    detector_response: str | None = Field(
        None, max_length=32, description="shared | per-visit | window:DAYS [shared]"
    )
    goal_pp: float | None = Field(
        None, gt=0, le=100, description="the least time whose budget is at most this, pp"
    )
    time_budget_h: float | None = Field(
        None, gt=0, le=10_000, description="the lowest budget within these hours"
    )
    visit_overhead_s: float | None = Field(
        None, ge=0, le=86_400, description="per visit, s [1800, a placeholder]"
    )
    roll_change_s: float | None = Field(
        None, ge=0, le=86_400, description="per roll change, s [600, a placeholder]"
    )
    throughput_scale: float | None = Field(
        None, ge=0.1, le=2, description="multiplies cgi-eetc's throughput [1]"
    )


class SetBody(_Body):
    """A new calibrator set (``polstd set create``)."""

    name: str = Field(min_length=1, max_length=128, description="the set's name")
    scenario: Literal["fpm", "nd"] = Field(description="the observing scenario its members are chosen for")
    band: int | str = Field(description="the CGI band")
    weak: str = Field(min_length=1, max_length=128, description="the weakly polarized star")
    polarized: Annotated[
        list[Annotated[str, Field(min_length=1, max_length=128)]], Field(min_length=2, max_length=2)
    ] = Field(description="the two polarized stars")
    description: str | None = Field(None, max_length=1000, description="what the set is for")
    force: bool = Field(False, description="create it despite the selection warnings")


class WatchBody(_Body):
    """Watch a set (its saved budgets run again when an ingest moves a member's fit) or stop."""

    watched: bool = Field(description="true to watch, false to stop")
