"""Candidate selection: named, reorderable cuts applied as a funnel (pure, vectorized over stars).

Default criteria (Mizuki et al. 2026): ecliptic latitude |β| > 54° (barycentric
true ecliptic of J2000), Gaia G ≤ 14, no Gaia neighbour within 12″ with
ΔG < 3, RUWE ≤ 1.4; samples ``faint`` (G ≥ 10.9 and, where V is known,
V ≥ 10.9) and ``bright`` (G < 9 and at least two independent polarization
measurements); classes ``polarized`` (p ≥ 2 %) and ``weak`` (p ≤ 0.5 %), p being
the current Band 1 prediction when there is one, else the measured p
(``p_from = "measured"`` in a class cut uses the measured p alone).

Each cut sees the stars that passed the previous cuts and sorts them into
pass, fail and *unknown* (a value it needs is missing).  By default unknown stars do not
go on to the next cut — they are never silently kept — and the funnel reports
how many there were at each step, so they are never silently dropped either.  With ``unknown="keep"``
they go on, and each candidate names the cuts it was unknown at (a fresh catalog has no Gaia data: every
Gaia cut is unknown there, and a planner still wants the candidates).

The paper's samples are built-in selections (:data:`BUILTIN_SELECTIONS`): ``cvz`` (the four cuts above),
``faint`` and ``bright`` (with their sample cut), usable wherever a saved selection's name is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from polstd.catalog.gaia import NEIGHBOUR_RADIUS_ARCSEC
from polstd.criteria import BRIGHT_MAX_MAG, FAINT_MIN_MAG, POLARIZED_MIN_PCT, WEAK_MAX_PCT
from polstd.errors import InputError


@dataclass
class StarColumns:
    """Per-star inputs of the selection (NaN = missing).

    Attributes
    ----------
    ecl_lat_deg, gaia_g, v_mag, ruwe
        As in the catalog.
    crossmatched
        True when the star has Gaia data (its neighbours were looked for).
    bright_neighbours
        Number of Gaia neighbours within the neighbour radius with ΔG below the limit.
    independent_measurements
        Distinct original references with a polarization measurement.
    p_pct
        Band 1 prediction when there is one, else the measured p (percent).
    measured_p_pct
        The error-weighted mean of the measured p (percent).
    p_origin
        ``"B1 prediction"`` or ``"measured"`` (or ``""``).
    """

    star_id: np.ndarray
    ecl_lat_deg: np.ndarray
    gaia_g: np.ndarray
    v_mag: np.ndarray
    ruwe: np.ndarray
    crossmatched: np.ndarray
    bright_neighbours: np.ndarray
    independent_measurements: np.ndarray
    p_pct: np.ndarray
    p_origin: np.ndarray
    measured_p_pct: np.ndarray
    variable: np.ndarray | None = None

    def __len__(self) -> int:
        return self.star_id.size


#: A neighbour within the Gaia neighbour radius less than this many magnitudes fainter is "bright".
NEIGHBOUR_DELTA_G = 3.0

CutFunction = Callable[[StarColumns, dict[str, Any]], tuple[np.ndarray, np.ndarray]]


def _ecliptic(s: StarColumns, o):
    beta = np.abs(s.ecl_lat_deg)
    return beta > o["min_abs_deg"], np.isnan(beta)


def _g_max(s: StarColumns, o):
    return s.gaia_g <= o["max"], np.isnan(s.gaia_g)


def _neighbours(s: StarColumns, o):
    return s.bright_neighbours == 0, ~s.crossmatched


def _ruwe(s: StarColumns, o):
    return s.ruwe <= o["max"], np.isnan(s.ruwe)


def _faint(s: StarColumns, o):
    limit = o["min_mag"]
    v_ok = np.isnan(s.v_mag) | (s.v_mag >= o.get("min_v", limit))
    return (s.gaia_g >= limit) & v_ok, np.isnan(s.gaia_g)


def _bright(s: StarColumns, o):
    return (s.gaia_g < o["max_mag"]) & (s.independent_measurements >= o["min_measurements"]), np.isnan(
        s.gaia_g
    )


def _class_p(s: StarColumns, o) -> np.ndarray:
    source = o["p_from"]
    if source not in ("prediction", "measured"):
        raise InputError(f"p_from must be 'prediction' or 'measured', got {source!r}")
    return s.p_pct if source == "prediction" else s.measured_p_pct


def _not_variable(s: StarColumns, o):
    variable = np.zeros(len(s), dtype=bool) if s.variable is None else s.variable
    return ~variable, np.zeros(len(s), dtype=bool)


def _polarized(s: StarColumns, o):
    p = _class_p(s, o)
    return p >= o["min_pct"], np.isnan(p)


def _weak(s: StarColumns, o):
    p = _class_p(s, o)
    return p <= o["max_pct"], np.isnan(p)


CUTS: dict[str, tuple[CutFunction, str]] = {
    "ecliptic_latitude": (_ecliptic, "|β| > {min_abs_deg}° (CVZ)"),
    "gaia_g_max": (_g_max, "G ≤ {max}"),
    "no_bright_neighbour": (
        _neighbours,
        f"no Gaia neighbour within {NEIGHBOUR_RADIUS_ARCSEC:g}″ with ΔG < {NEIGHBOUR_DELTA_G:g}",
    ),
    "ruwe": (_ruwe, "RUWE ≤ {max}"),
    "sample_faint": (_faint, "faint: G ≥ {min_mag} and V ≥ {min_mag} where known"),
    "sample_bright": (_bright, "bright: G < {max_mag} and ≥ {min_measurements} independent measurements"),
    "class_polarized": (_polarized, "polarized: p ≥ {min_pct} % ({p_from})"),
    "class_weak": (_weak, "weak: p ≤ {max_pct} % ({p_from})"),
    "not_variable": (_not_variable, "not flagged variable (epochs inconsistent, or a variable object type)"),
}
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "ecliptic_latitude": {"min_abs_deg": 54.0},
    "gaia_g_max": {"max": 14.0},
    "no_bright_neighbour": {},
    "ruwe": {"max": 1.4},
    "sample_faint": {"min_mag": FAINT_MIN_MAG},
    "sample_bright": {"max_mag": BRIGHT_MAX_MAG, "min_measurements": 2},
    "class_polarized": {"min_pct": POLARIZED_MIN_PCT, "p_from": "prediction"},
    "class_weak": {"max_pct": WEAK_MAX_PCT, "p_from": "prediction"},
    "not_variable": {},
}
#: The values an option may take: numbers, or one of these words.
OPTION_WORDS = {"p_from": ("prediction", "measured")}
DEFAULT_CUTS = ("ecliptic_latitude", "gaia_g_max", "no_bright_neighbour", "ruwe")


@dataclass(frozen=True)
class Cut:
    """A named cut and its options."""

    name: str
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def description(self) -> str:
        template = CUTS[self.name][1]
        return template.format(**{**DEFAULT_OPTIONS.get(self.name, {}), **self.options})


@dataclass(frozen=True)
class FunnelStep:
    """Stars considered by a cut, remaining after it, and undecidable at it."""

    cut: str
    description: str
    considered: int
    remaining: int
    unknown: int


def describe_cuts() -> str:
    """Every cut with its options and defaults (for --help and the docs)."""
    lines = []
    for name, options in DEFAULT_OPTIONS.items():
        settings = ", ".join(f"{k} = {v!r}" for k, v in options.items()) or "no options"
        lines.append(f"{name}: {CUTS[name][1].format(**options)} ({settings})")
    return "\n".join(lines)


def _option_value(cut: str, key: str, value, path: str):
    """A cut option's value: a number (not a string such as "1.2", not a boolean) or one of its words."""
    if key in OPTION_WORDS:
        if value not in OPTION_WORDS[key]:
            raise InputError(
                f"must be one of {', '.join(OPTION_WORDS[key])}, got {value!r}",
                file=path,
                field=f"{cut}.{key}",
            )
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"must be a number, got {value!r}", file=path, field=f"{cut}.{key}")
    return float(value)


def _read_toml(path: str) -> dict:
    from polstd.io.text_files import read_toml

    return read_toml(path, "the criteria")


def _cut_of(entry, i: int, path: str) -> Cut:
    name = entry.get("name") if isinstance(entry, dict) else None
    if not isinstance(name, str) or name not in CUTS:
        raise InputError(
            f"cut {i}: unknown name {name!r} (known: {', '.join(CUTS)})", file=path, field="name"
        )
    options = {k: v for k, v in entry.items() if k != "name"}
    unknown = set(options) - set(DEFAULT_OPTIONS[name])
    if unknown:
        raise InputError(
            f"cut {name}: unknown option(s) {', '.join(sorted(unknown))} (known: "
            f"{', '.join(DEFAULT_OPTIONS[name]) or 'none'})",
            file=path,
            field=name,
        )
    return Cut(name, {k: _option_value(name, k, v, path) for k, v in options.items()})


def read_criteria(path: str | Path) -> list[Cut]:
    """The cuts of a TOML file: ``[[cut]]`` tables with a ``name`` and the cut's options, in order."""
    path = str(path)
    entries = _read_toml(path).get("cut", [])
    if not isinstance(entries, list) or not entries:
        raise InputError("expected [[cut]] tables with a name", file=path)
    return [_cut_of(entry, i, path) for i, entry in enumerate(entries, start=1)]


def criteria(sample: str = "all", pol_class: str = "all", toml_path: str | Path | None = None) -> list[Cut]:
    """The cuts to apply: the TOML file's list (``[[cut]] name = ...``, in order), else the defaults,
    then the sample and class cuts (unless the TOML already has them); for polarized standards also
    ``not_variable`` (a standard's polarization must be stable)."""
    if sample not in ("faint", "bright", "all"):
        raise InputError(f"unknown sample {sample!r}: faint, bright or all", field="sample")
    if pol_class not in ("polarized", "weak", "all"):
        raise InputError(f"unknown class {pol_class!r}: polarized, weak or all", field="pol_class")
    cuts = read_criteria(toml_path) if toml_path is not None else [Cut(name) for name in DEFAULT_CUTS]
    names = {c.name for c in cuts}
    if sample != "all" and f"sample_{sample}" not in names:
        cuts.append(Cut(f"sample_{sample}"))
    if pol_class != "all" and f"class_{pol_class}" not in names:
        cuts.append(Cut(f"class_{pol_class}"))
    if pol_class == "polarized" and "not_variable" not in names:
        cuts.append(Cut("not_variable"))
    return cuts


#: What to do with a star a cut cannot decide (a value it needs is missing).
UNKNOWN_POLICIES = ("drop", "keep")
#: The paper's samples as selections anyone can name (sample, class), built from the catalog when used.
BUILTIN_SELECTIONS = {"cvz": ("all", "all"), "faint": ("faint", "all"), "bright": ("bright", "all")}


def apply_cuts(
    stars: StarColumns, cuts: list[Cut], unknown: str = "drop"
) -> tuple[np.ndarray, list[FunnelStep], np.ndarray]:
    """The boolean mask of the candidates, the funnel, and (stars × cuts) where each cut could not decide.

    Parameters
    ----------
    stars
        The catalog's columns.
    cuts
        The cuts, in order.
    unknown
        ``drop`` (a star a cut cannot decide goes no further) or ``keep`` (it goes on).

    Returns
    -------
    tuple
        The candidates' mask, the funnel (one step per cut), and the undecided matrix.
    """
    if unknown not in UNKNOWN_POLICIES:
        raise InputError(f"choose keep or drop, got {unknown!r}", field="unknown")
    remaining = np.ones(len(stars), dtype=bool)
    funnel, undecided = [], np.zeros((len(stars), len(cuts)), dtype=bool)
    for k, cut in enumerate(cuts):
        function = CUTS[cut.name][0]
        passes, cannot = function(stars, {**DEFAULT_OPTIONS.get(cut.name, {}), **cut.options})
        considered = int(remaining.sum())
        undecided[:, k] = remaining & cannot
        remaining = remaining & ((passes & ~cannot) | (cannot if unknown == "keep" else False))
        funnel.append(
            FunnelStep(
                cut.name, cut.description, considered, int(remaining.sum()), int(undecided[:, k].sum())
            )
        )
    return remaining, funnel, undecided
