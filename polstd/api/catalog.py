"""The catalog as a Python object: :class:`Catalog`, for notebooks and scripts (the CLI and the web service
are clients of the same use cases and serializers)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from polstd.api.results import BudgetResult, StarView, VisibilityResult, candidates_table
from polstd.errors import InputError


def _date_text(value) -> str | None:
    """A date for the use cases from a Time, date, datetime or ISO string (None: the default)."""
    if value is None:
        return None
    iso = getattr(value, "isot", None)
    if iso is not None:  # astropy Time (any scale): its UTC date
        return value.utc.isot[:10]
    return str(value)[:10] if hasattr(value, "isoformat") else str(value)


class Catalog:
    """A polstd catalog database (SQLite by default, PostgreSQL for a team).

    Parameters
    ----------
    url
        SQLAlchemy URL (``sqlite:///path``, ``postgresql+psycopg://...``); None: ``$POLSTD_DB``, else the
        SQLite file in the user data directory.  A new database is migrated to the current schema with the
        built-in standards; an outdated one is refused with the command that upgrades it.

    Examples
    --------
    >>> cat = polstd.Catalog()                                   # doctest: +SKIP
    >>> cat.budget("fpm", band=1, n=100_000, seed=2026).to_table()  # doctest: +SKIP
    """

    def __init__(self, url: str | None = None, *, on_wait: Callable[[str], None] | None = None):
        from polstd.services.database import open_catalog

        self._engine, self.created = open_catalog(url)
        self._owns_engine = True
        #: Told, once, when a write must wait for another polstd writing to the same catalog.
        self.on_wait = on_wait

    @classmethod
    def sharing(cls, engine, *, on_wait: Callable[[str], None] | None = None) -> Catalog:
        """A Catalog on an engine its caller owns (a server's): closing it leaves the engine open."""
        catalog = cls.__new__(cls)
        catalog._engine, catalog.created, catalog.on_wait = engine, False, on_wait
        catalog._owns_engine = False
        return catalog

    @property
    def url(self) -> str:
        """The database URL (password hidden)."""
        return self._engine.url.render_as_string(hide_password=True)

    def _uow(self):
        from polstd.db import UnitOfWork

        return UnitOfWork(self._engine, on_wait=self.on_wait)

    def close(self) -> None:
        """Release the database connections (not those of an engine it shares)."""
        if self._owns_engine:
            self._engine.dispose()

    def __enter__(self) -> Catalog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Catalog({self.url!r})"

    # ---- stars and selections -----------------------------------------------------------------------------

    def star(self, name: str, *, spectra_dir: str | None = None) -> StarView:
        """A star by any of its names (``HD204827``, ``hd 204827``, ``V* ...``); NotFoundError with the closest
        names otherwise."""
        from polstd.services.star_details import star_details

        return StarView(star_details(self._uow(), name, spectra_dir))

    def select(
        self, sample: str = "all", cls: str = "all", criteria: str | None = None, unknown: str = "drop"
    ):
        """The candidates that pass the selection cuts (a QTable with units and a SkyCoord column ``coord``;
        ``meta["funnel"]`` says how many stars each cut kept, and how many it could not decide).

        Parameters
        ----------
        sample
            all | faint | bright.
        cls
            all | polarized | weak.
        criteria
            A TOML file of cuts.
        unknown
            drop | keep the stars a cut cannot decide (without Gaia data, every Gaia cut).

        Returns
        -------
        astropy.table.QTable
            The candidates.
        """
        from polstd.services.candidate_selection import run_selection, selection_json

        return candidates_table(selection_json(run_selection(self._uow(), sample, cls, criteria, unknown)))

    def ingest_measurements(
        self, path: str, *, source: str | None = None, reference: str | None = None, p_unit: str | None = None
    ) -> dict[str, Any]:
        """Ingest a table of polarimetry (``polstd ingest measurements``) and refit the stars it touches;
        returns the report (JSON-ready: measurements, new stars, each refit with its before → after)."""
        from polstd.services.measurement_ingest import ingest_measurements

        return ingest_measurements(self._uow(), path, source, reference, p_unit=p_unit).to_dict()

    # ---- calibrator sets and budgets ------------------------------------------------------------------------

    def sets(self, values: str | None = None) -> list[dict[str, Any]]:
        """Every calibrator set with its per-band values and where they come from (``polstd sets --json``);
        ``values``: published | current | fit:ID (default: each set's own)."""
        from polstd.services.set_values import summarize_sets

        return [s.to_dict() for s in summarize_sets(self._uow(), values)]

    def budget(
        self,
        set_name: str,
        band: int = 1,
        n: int = 100_000,
        seed: int | None = None,
        *,
        target_p_pct: float | str | tuple[float, ...] | None = None,
        target_pa_deg: float | str | tuple[float, ...] | None = None,
        flat_pct: float | None = None,
        cti_pct: float | None = None,
        noise_target_pct: float | None = None,
        noise_cal_pct: float | tuple[float, float, float] | None = None,
        snr_cal: float | None = None,
        snr_target: float | None = None,
        exposure_s: float | tuple[float, float, float] | None = None,
        dither: bool | None = None,
        f_enc: float | None = None,
        nominal_roll_deg: float | None = None,
        roll_offsets_deg: tuple[float, ...] | None = None,
        mueller: str | None = None,
        weak_as_measured: bool | None = None,
        weak_draw: str | None = None,
        detector_response: str | None = None,
        target_detector_per_roll: bool | None = None,
        member_dates: tuple[str, ...] | None = None,
        member_rolls_deg: tuple[tuple[float, ...], ...] | None = None,
        axis_offset_deg: float | None = None,
        values: str | None = None,
        sign: str | None = None,
        reconstruction: str | None = None,
        plan: str | None = None,
        geometry: str | None = None,
        progress=None,
        executor=None,
    ) -> BudgetResult:
        """The LPF error budget of a calibrator set: the same numbers as ``polstd budget SET --band B -n N
        --seed S``. None means the command's default; the names are those of the budget JSON's ``config``.

        Parameters
        ----------
        set_name, band
            The set and the CGI band.
        n, seed
            Realizations per run and the seed [2026].
        target_p_pct
            target LPF(s), % [20].
        target_pa_deg
            target PA(s), deg, or ``all`` (12 over 0-165°) [30].
        flat_pct
            flat-field error per channel, % [0.5].
        cti_pct
            CTI error per channel, % [1.0].
        noise_target_pct
            the target's noise per channel, % [1.0].
        noise_cal_pct
            the calibrators' noise per channel, %: one or one each [the set's, 0.33].
        snr_cal
            the calibrators' total-flux SNR instead of ``noise_cal_pct``.
        snr_target
            the target's total-flux SNR instead of ``noise_target_pct``.
        exposure_s
            the calibrators' noise from the exposure model: seconds of frames per prism and roll, one or one each.
        dither
            3×3 dithered observations [the set's].
        f_enc
            the aperture's enclosed fraction [the Airy PSF's].
        nominal_roll_deg
            the nominal roll, deg [chosen].
        roll_offsets_deg
            the offsets about the nominal roll, deg [±15].
        mueller
            ``model`` | ``identity`` | a JSON file [model].
        weak_as_measured
            use the weak star's measured polarization in X [False].
        weak_draw
            ``qu`` | ``paper``: how the weak star's errors are drawn [qu].
        detector_response
            ``shared`` | ``per-visit`` | ``window:DAYS`` [shared].
        target_detector_per_roll
            the target's detector response drawn at each roll [True].
        member_dates
            each member on this date (YYYY-MM-DD, one or three).
        member_rolls_deg
            the rolls of each calibrator and then the target.
        axis_offset_deg
            the CGI axis offset, deg [0].
        values
            ``published`` | ``current`` | ``fit:ID`` | ``fit:ID1,ID2,ID3`` [the set's].
        sign
            ``minus`` | ``plus``: the roll's sign in θ' = θ ∓ PA_APER [minus].
        reconstruction
            ``full`` | ``corgidrp`` [full].
        plan
            a saved plan's member rolls (a name, or ``latest``).
        geometry
            ``auto`` | ``common`` | ``member`` [auto].
        progress
            A callback of the realizations done.
        executor
            A :class:`polstd.execution.DaskExecutor` to run the chunks on a cluster (the same numbers).

        Returns
        -------
        BudgetResult
            ``to_dict()`` is ``polstd budget --json``.
        """
        from polstd.budget.configuration import DEFAULT_SEED, BudgetRequest
        from polstd.services.budget_runs import execute_budget, prepare_budget

        options: dict[str, Any] = {
            name: value
            for name, value in (
                ("target_p_pct", target_p_pct),
                ("target_pa_deg", target_pa_deg),
                ("flat_pct", flat_pct),
                ("cti_pct", cti_pct),
                ("noise_target_pct", noise_target_pct),
                ("noise_cal_pct", noise_cal_pct),
                ("snr_cal", snr_cal),
                ("snr_target", snr_target),
                ("exposure_s", exposure_s),
                ("dither", dither),
                ("f_enc", f_enc),
                ("nominal_roll_deg", nominal_roll_deg),
                ("roll_offsets_deg", roll_offsets_deg),
                ("mueller", mueller),
                ("weak_as_measured", weak_as_measured),
                ("weak_draw", weak_draw),
                ("detector_response", detector_response),
                ("target_detector_per_roll", target_detector_per_roll),
                ("member_dates", member_dates),
                ("member_rolls_deg", member_rolls_deg),
                ("axis_offset_deg", axis_offset_deg),
                ("values", values),
                ("sign", sign),
                ("reconstruction", reconstruction),
                ("plan", plan),
                ("geometry", geometry),
            )
            if value is not None
        }
        request = BudgetRequest(
            set_name=set_name,
            band=band,
            realizations=n,
            seed=DEFAULT_SEED if seed is None else seed,
            **options,
        )
        prepared = prepare_budget(self._uow(), request)
        return BudgetResult(execute_budget(prepared, progress=progress, executor=executor))

    def plan(
        self,
        set_name: str,
        band: int = 1,
        *,
        start: str | None = None,
        end: str | None = None,
        objective: str | None = None,
        sign: str | None = None,
        realizations: int | None = None,
        screen_realizations: int | None = None,
        seed: int | None = None,
        target_p_pct: float | str | tuple[float, ...] | None = None,
        target_pa_deg: float | str | tuple[float, ...] | None = None,
        axis_offset_deg: float | None = None,
        values: str | None = None,
        mueller: str | None = None,
        reconstruction: str | None = None,
        detector_response: str | None = None,
        goal_pp: float | None = None,
        time_budget_h: float | None = None,
        visit_overhead_s: float | None = None,
        roll_change_s: float | None = None,
        throughput_scale: float | None = None,
        executor=None,
    ):
        """The budget-optimal dates and rolls of a set's members, and with a goal the plan in observing time: the
        same plan as ``polstd plan SET --band B``. None means the command's default.

        Parameters
        ----------
        set_name, band
            The set and the CGI band.
        start, end
            The period searched (YYYY-MM-DD; the CGI's first year by default).
        objective
            ``mean`` | ``worst`` | ``pa=DEG`` over the target PAs [mean].
        sign
            ``robust`` | ``minus`` | ``plus`` [the catalog's convention].
        realizations, screen_realizations, seed
            The confirmation's N per run [20,000], the screening's [2,000], the seed [2026].
        target_p_pct, target_pa_deg
            The targets [20 %, all 12 PAs].
        axis_offset_deg
            The CGI axis offset [the catalog's convention].
        values, mueller, reconstruction
            As for :meth:`budget`.
        detector_response
            ``shared`` | ``per-visit`` | ``window:DAYS`` [shared].
        goal_pp, time_budget_h
            The plan in time: the least time to this budget, or the lowest budget within these hours.
        visit_overhead_s, roll_change_s
            Per visit and per roll change (placeholders: 1800 s, 600 s).
        throughput_scale
            Multiplies cgi-eetc's throughput [1].
        executor
            A :class:`polstd.execution.DaskExecutor` for the Monte Carlo's chunks.

        Returns
        -------
        polstd.budget.planning.SetPlan
            ``to_dict()`` is the JSON of ``polstd plan --json``.
        """
        from polstd.services.plans import PlanRequest, plan_set

        given: dict[str, Any] = {
            name: value
            for name, value in (
                ("start", start),
                ("end", end),
                ("objective", objective),
                ("sign", sign),
                ("realizations", realizations),
                ("screen_realizations", screen_realizations),
                ("seed", seed),
                ("target_p_pct", target_p_pct),
                ("target_pa_deg", target_pa_deg),
                ("axis_offset_deg", axis_offset_deg),
                ("values", values),
                ("mueller", mueller),
                ("reconstruction", reconstruction),
                ("detector_response", detector_response),
                ("goal_pp", goal_pp),
                ("time_budget_h", time_budget_h),
                ("visit_overhead_s", visit_overhead_s),
                ("roll_change_s", roll_change_s),
                ("throughput_scale", throughput_scale),
            )
            if value is not None
        }
        return plan_set(self._uow(), PlanRequest(set_name=set_name, band=band, **given), executor=executor)

    def followup(
        self,
        set_name: str,
        band: int = 1,
        *,
        goal_pp: float | None = None,
        start: str | None = None,
        days: int = 365,
        n: int = 20_000,
        seed: int | None = None,
        plan: str | None = None,
        values: str | None = None,
    ) -> dict[str, Any]:
        """The HONIR follow-up that would lower a set's budget most: the same as ``polstd plan followup --json``.

        Parameters
        ----------
        set_name, band
            The set and the CGI band.
        goal_pp
            Rank first what reaches this budget (pp).
        start, days
            The HONIR period (first night ``YYYY-MM-DD``, today by default).
        n, seed
            Realizations of each budget and the seed.
        plan
            A saved plan's geometry instead of the set's default.
        values
            published | current | fit:ID | fit:ID1,ID2,ID3.

        Returns
        -------
        dict
            ``budget_pp``, ``precision``, ``members`` and the ranked ``recommendations``.
        """
        from polstd.budget.configuration import DEFAULT_SEED
        from polstd.services.followup import FollowupRequest, followup

        request = FollowupRequest(
            set_name=set_name,
            band=band,
            goal_pp=goal_pp,
            realizations=n,
            seed=DEFAULT_SEED if seed is None else seed,
            start=start,
            days=days,
            values=values,
            plan=plan,
        )
        return followup(self._uow(), request)

    def etc(
        self,
        star: str | None = None,
        *,
        band: int = 1,
        scenario: str = "fpm",
        nd: str | None = None,
        vmag: float | None = None,
        sptype: str | None = None,
        noise_pct: float | None = None,
        snr: float | None = None,
        exposure_s: float | None = None,
        frames: int | None = None,
        frame_time_s: float | None = None,
        em_gain: float | None = None,
        dithered: bool = True,
        f_enc: str | float | None = None,
        throughput_scale: float = 1.0,
        spectra_dir: str | None = None,
    ):
        """A calibrator visit's exposure: the same numbers as ``polstd etc``.

        Parameters
        ----------
        star
            A catalog star (its V, else Gaia G and BP-RP; its spectral type or colour for the spectrum), or
            None with ``vmag`` (and ``sptype``).
        band, scenario, nd
            Band 1 or 4; ``fpm`` (no ND, star clear of the mask) or ``nd`` (``ND225`` or ``ND475``).
        vmag, sptype
            The star when ``star`` is None.
        noise_pct, snr, exposure_s
            The goal (one of them): per-channel noise (%), total-flux SNR, or the exposure per prism (s).
        frames, frame_time_s, em_gain
            Fix part of the detector setting.
        dithered
            A 3x3 dither (frames in multiples of 9).
        f_enc
            ``paper`` (0.70, default), ``airy`` (the budget's dithered Airy value) or a number.
        throughput_scale
            Multiplies cgi-eetc's throughput (0.1-2).
        spectra_dir
            A Kurucz grid (default ``$POLSTD_SPECTRA``; else blackbodies).

        Returns
        -------
        polstd.exposure.calculator.ExposureResult
            Both prisms' settings; ``to_dict()`` is ``polstd etc --json``.
        """
        from polstd.services.exposure_runs import VisitCommand, brightness, catalog_brightness, run_exposure

        if (star is None) == (vmag is None):
            raise InputError("give either a catalog star or vmag", field="vmag")
        target = (
            catalog_brightness(self._uow(), star, spectra_dir)
            if star is not None
            else brightness(v_mag=vmag, spectral_type=sptype, spectra_dir=spectra_dir)
        )
        command = VisitCommand(
            band=band,
            scenario=scenario,
            nd=nd,
            noise_pct=noise_pct,
            snr=snr,
            exposure_s=exposure_s,
            frames=frames,
            frame_time_s=frame_time_s,
            em_gain=em_gain,
            dithered=dithered,
            f_enc=f_enc,
            throughput_scale=throughput_scale,
        )
        return run_exposure(target, command)

    def suggest(self, scenario: str, band: int = 1, *, executor=None, progress=None, **options):
        """The best calibrator triplets of a candidate pool: the same ranking as ``polstd set suggest
        --scenario S --band B`` (``options`` are the fields of
        :class:`polstd.services.set_suggestion.SuggestionRequest`: ``selection``, ``start``, ``end``,
        ``top``, ``confirm``, ``realizations``, ``seed``, ``objective``, ``sign``, ``common_date`` ...).
        Returns a :class:`polstd.api.results.SuggestionResult`."""
        from polstd.api.results import SuggestionResult
        from polstd.services.set_suggestion import suggest_sets

        return SuggestionResult(
            suggest_sets(self._uow(), scenario, band, progress=progress, executor=executor, **options)
        )

    def save_budget(self, result: BudgetResult) -> int:
        """Store a budget run in the catalog (as ``polstd budget SET --save`` does); returns its id."""
        from polstd.services.budget_runs import save_budget_report

        return save_budget_report(self._uow(), result.to_dict())

    def saved_budget(self, run_id: int) -> BudgetResult:
        """A saved budget run (``polstd budget show ID --json``, with ``stale``)."""
        from polstd.services.budget_listing import saved_run_report

        return BudgetResult(saved_run_report(self._uow(), run_id))

    # ---- visibility ---------------------------------------------------------------------------------------

    def visibility(
        self,
        target: str | list[str],
        observatory: str = "roman",
        start=None,
        end=None,
        *,
        selection: str | None = None,
        executor=None,
    ) -> VisibilityResult:
        """When Roman (``roman``), HONIR (``honir``) or a site (``LAT,LON,ELEV_M``) can observe a set's
        members (``target`` a set name) or stars (a list of names), from ``start`` to ``end`` (Time, date or
        ISO string; default: the CGI period); ``executor`` (:class:`polstd.DaskExecutor`) computes the stars
        in tasks on a cluster, with the same result."""
        from polstd.services.visibility_queries import stars_for

        uow = self._uow()
        names, set_name = (list(target), None) if isinstance(target, list | tuple) else (None, target)
        if selection is not None:
            names, set_name = None, None
        targets = stars_for(uow, names, set_name, selection)
        first, last = _date_text(start), _date_text(end)
        if observatory.lower() == "roman":
            from polstd.observing.visibility import roman_visibility

            visibility = roman_visibility(targets, first, last, executor=executor)
            return VisibilityResult(visibility.to_dict(), visibility)
        from polstd.services.ground_planning import visibility_from_site

        return VisibilityResult(visibility_from_site(targets, observatory, first, last, executor=executor))
