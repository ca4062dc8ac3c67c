"""What the Python API returns: results with the same JSON as the CLI (``to_dict``), astropy tables
(``to_table``) and figures (``plot(ax=None)``).  Percent for polarization, degrees for angles; budget values
are percentage points of LPF, given the unit ``%``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from polstd.io.tables import add_sky_coord, typed_table

TERM_COLUMNS = {
    "term": ("text", None),
    "star": ("text", None),
    "label": ("text", None),
    "input": ("text", None),
    **{
        k: ("float", "%")
        for k in (
            "rmse_pp",
            "rmse_se_pp",
            "bias_pp",
            "bias_se_pp",
            "scatter_pp",
            "scatter_se_pp",
            "median_pp",
            "p16_pp",
            "p84_pp",
        )
    },
    "fraction_beyond_5pp": ("float", None),
}


@dataclass(frozen=True)
class BudgetResult:
    """A budget run: the object of ``polstd budget SET --json``, with astropy and matplotlib views."""

    report: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``polstd budget --json`` (see README for its keys)."""
        return self.report

    @property
    def is_grid(self) -> bool:
        """Whether the run covers a grid of targets (``--target-pa all``): ``targets`` and ``summary``."""
        return "targets" in self.report

    def to_table(self):
        """One row per budget line, then ``total`` (QTable; percentage points in ``%``); for a grid of
        targets, those rows for every target, with its ``target_p`` and ``target_pa`` columns."""
        from polstd.budget.report import term_label

        points = self.report["targets"] if self.is_grid else [self.report]
        rows = []
        for point in points:
            target = {
                "target_p": point["config"]["target_p_pct"],
                "target_pa": point["config"]["target_pa_deg"],
            }
            rows += [{**target, **t, "label": term_label(t)} for t in point["terms"]]
            rows.append({**target, "term": "total", "label": "Total (all terms at once)", **point["total"]})
        meta = {k: self.report[k] for k in ("set", "band", "realizations", "seed", "code_version")}
        if self.is_grid:
            meta["summary"] = dict(self.report["summary"])
        columns = {"target_p": ("float", "%"), "target_pa": ("float", "deg"), **TERM_COLUMNS}
        return typed_table(rows, columns, meta={**meta, "warnings": list(self.report["warnings"])})

    def plot(self, ax=None):
        """The bar chart of the lines (log axis when a term is heavy-tailed), or for a grid of targets the
        total against the target PA; returns the figure."""
        from polstd.plots import budget_figure, budget_grid_figure

        return budget_grid_figure(self.report, ax=ax) if self.is_grid else budget_figure(self.report, ax=ax)

    @property
    def total_rmse(self):
        """The total RMSE as a Quantity (percentage points); for a grid of targets, its mean over the grid
        (``summary["worst_rmse_pp"]`` is the worst)."""
        from astropy import units as u

        if self.is_grid:
            return self.report["summary"]["mean_rmse_pp"] * u.percent
        return self.report["total"]["rmse_pp"] * u.percent

    @property
    def warnings(self) -> list[str]:
        return list(self.report["warnings"])


MEASUREMENT_COLUMNS = {
    "source": ("text", None),
    "filter": ("text", None),
    "wavelength_nm": ("float", "nm"),
    "p": ("float", "%"),
    "p_err": ("float", "%"),
    "pa": ("float", "deg"),
    "pa_err": ("float", "deg"),
    "q": ("float", "%"),
    "q_err": ("float", "%"),
    "u": ("float", "%"),
    "u_err": ("float", "%"),
    "epoch": ("time", None),
    "kind": ("text", None),
    "reference": ("text", None),
    "flags": ("text", None),
}
PREDICTION_COLUMNS = {
    "band": ("text", None),
    "p": ("float", "%"),
    "p_err": ("float", "%"),
    "p_err_cov": ("float", "%"),
    "pa": ("float", "deg"),
    "pa_err": ("float", "deg"),
}


@dataclass(frozen=True)
class StarView:
    """One star of the catalog: ``polstd star NAME --json`` as ``to_dict()``, with astropy views."""

    details: dict[str, Any] = field(repr=False)

    @property
    def name(self) -> str:
        return self.details["star"]

    @property
    def identifiers(self) -> tuple[str, ...]:
        return tuple(self.details["identifiers"])

    @property
    def coord(self):
        """The ICRS position (with its proper motion and epoch when known) as a SkyCoord."""
        from astropy import units as u
        from astropy.coordinates import SkyCoord
        from astropy.time import Time

        d = self.details
        extra = {}
        if d.get("pmra_mas_yr") is not None and d.get("pmdec_mas_yr") is not None:
            extra = {
                "pm_ra_cosdec": d["pmra_mas_yr"] * u.mas / u.yr,
                "pm_dec": d["pmdec_mas_yr"] * u.mas / u.yr,
            }
        if d.get("position_epoch") is not None:
            extra["obstime"] = Time(d["position_epoch"], format="jyear")  # a Julian epoch (TT)
        return SkyCoord(ra=d["ra"] * u.deg, dec=d["dec"] * u.deg, frame="icrs", **extra)

    @property
    def flags(self) -> tuple[str, ...]:
        fit = self.details.get("fit") or {}
        return tuple(dict.fromkeys([*self.details.get("flags", []), *fit.get("flags", [])]))

    @property
    def fit(self) -> dict[str, Any] | None:
        """The current fit (the JSON of ``polstd fit``), or None."""
        return self.details.get("fit")

    @property
    def measurements(self):
        """The star's measurements (QTable: percent, degrees, nm; epochs as Time, UTC)."""
        return typed_table(self.details["measurements"], MEASUREMENT_COLUMNS)

    @property
    def predictions(self):
        """The current fit's CGI Band 1-4 predictions (QTable; empty without a fit)."""
        fit = self.details.get("fit") or {}
        rows = [{"band": band, **p} for band, p in (fit.get("predictions") or {}).items()]
        return typed_table(rows, PREDICTION_COLUMNS)

    def to_dict(self) -> dict[str, Any]:
        return self.details

    def plot(self, ax=None):
        """p, q and u against wavelength with the fit and the band predictions; returns the figure."""
        from polstd.plots import serkowski_figure

        return serkowski_figure(self.details, ax=ax)


def candidates_table(selection: dict[str, Any]):
    """The candidates of a selection (``polstd select --json``) as a QTable with a SkyCoord column ``coord``;
    the funnel and the criteria in ``meta``."""
    from polstd.services.candidate_selection import CANDIDATE_COLUMNS

    table = typed_table(
        selection["candidates"],
        CANDIDATE_COLUMNS,
        meta={"funnel": selection["funnel"], "criteria": selection["criteria"]},
    )
    return add_sky_coord(table)


SUGGESTION_COLUMNS = {
    "rank": ("int", None),
    "tied": ("bool", None),
    "weak": ("text", None),
    "polarized_1": ("text", None),
    "polarized_2": ("text", None),
    "total_rmse": ("float", "%"),
    "total_rmse_se": ("float", "%"),
    "screening_rmse": ("float", "%"),
    "first_order_rmse": ("float", "%"),
    "dominant_term": ("text", None),
    "condition_number": ("float", None),
    "weak_date": ("time", None),
    "polarized_1_date": ("time", None),
    "polarized_2_date": ("time", None),
    "flagged": ("text", None),
    "weak_fit_id": ("int", None),
    "polarized_1_fit_id": ("int", None),
    "polarized_2_fit_id": ("int", None),
}

#: The members of a suggestion line, in the order of its ``members``.
_MEMBER_LABELS = ("weak", "polarized_1", "polarized_2")


@dataclass(frozen=True)
class SuggestionResult:
    """The ranked triplets of a pool: ``polstd set suggest --json`` as ``to_dict()``, a QTable of the
    suggestions (LPF errors in percentage points, given the unit ``%``; the members' dates as Time, UTC; the
    fit or published prediction each member's values come from)."""

    report: dict[str, Any] = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return self.report

    def to_table(self, *, every_confirmed: bool = False):
        """One row per suggestion (``every_confirmed``: per confirmed triplet), best first; the members'
        dates only under the plan objective (the common-date model has none of its own)."""
        lines = self.report["all_confirmed" if every_confirmed else "suggestions"]
        rows = []
        for line in lines:
            dates = line.get("dates") or [None, None, None]
            rows.append(
                {
                    "rank": line.get("rank"),
                    "tied": line.get("tied"),
                    "weak": line["weak"],
                    "polarized_1": line["polarized"][0],
                    "polarized_2": line["polarized"][1],
                    "total_rmse": line["total_rmse_pp"],
                    "total_rmse_se": line["total_rmse_se_pp"],
                    "screening_rmse": line["screening_rmse_pp"],
                    "first_order_rmse": line.get("first_order_rmse_pp"),
                    "dominant_term": line["dominant_term"],
                    "condition_number": line["condition_number"],
                    "weak_date": dates[0],
                    "polarized_1_date": dates[1],
                    "polarized_2_date": dates[2],
                    "flagged": ", ".join(line.get("flagged", [])),
                    **{
                        f"{label}_fit_id": member["provenance"]["fit_id"]
                        for label, member in zip(_MEMBER_LABELS, line.get("members", []), strict=False)
                    },
                }
            )
        keys = ("model", "scenario", "band", "objective", "sign", "triplets", "realizations", "seed")
        return typed_table(
            rows, SUGGESTION_COLUMNS, meta={k: self.report[k] for k in keys if k in self.report}
        )


WINDOW_COLUMNS = {"star": ("text", None), "start": ("time", None), "end": ("time", None)}


@dataclass(frozen=True)
class VisibilityResult:
    """When an observatory can observe stars: ``polstd visibility --json`` as ``to_dict()``; the windows as a
    QTable of Time (UTC)."""

    data: dict[str, Any] = field(repr=False)
    figure_source: Any = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return self.data

    @property
    def windows(self):
        """One row per window: star, start, end (Time, UTC)."""
        rows = [
            {"star": s["star"], "start": a, "end": b} for s in self.data["stars"] for a, b in s["windows"]
        ]
        return typed_table(rows, WINDOW_COLUMNS)

    def to_table(self):
        """One row per star: CVZ (Roman) or mean hours (ground), the fraction of days, the number of windows."""
        rows = [
            {
                "star": s["star"],
                "cvz": s.get("cvz"),
                "mean_hours": s.get("mean_hours"),
                "fraction_visible": s["fraction_visible"],
                "windows": len(s["windows"]),
            }
            for s in self.data["stars"]
        ]
        return typed_table(
            rows,
            {
                "star": ("text", None),
                "cvz": ("bool", None),
                "mean_hours": ("float", "h"),
                "fraction_visible": ("float", None),
                "windows": ("int", None),
            },
        )

    def plot(self, ax=None, *, observed_nights: Sequence[str] = ()):
        """Roman windows per star (or hours per night from a ground site, with the ``observed_nights``, ISO
        dates, drawn as a strip); returns the figure."""
        from polstd.plots import ground_hours_figure, roman_visibility_figure

        if self.figure_source is not None:
            return roman_visibility_figure(self.figure_source, ax=ax)
        return ground_hours_figure(self.data, ax=ax, observed_nights=observed_nights)
