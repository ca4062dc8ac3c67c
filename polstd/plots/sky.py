"""The all-sky map of the candidates, with the Roman-visible zone of the selection (|β| above its cut)."""

from __future__ import annotations

from typing import Any

import numpy as np

from polstd.errors import InputError
from polstd.plots.common import figure_and_axes

FRAMES = ("icrs", "galactic")
_CLASS_STYLE = {
    "polarized": ("tab:red", "polarized"),
    "weak": ("tab:blue", "weak"),
    "intermediate": ("0.55", "intermediate"),
    None: ("0.8", "no prediction"),
}


def _wrap(longitude_deg: np.ndarray) -> np.ndarray:
    """Longitudes in radians in [-π, π), east to the left (the astronomer's view)."""
    return -np.deg2rad((np.asarray(longitude_deg) + 180.0) % 360.0 - 180.0)


def _to_frame(ra_deg, dec_deg, frame: str):
    if frame == "icrs":
        return np.asarray(ra_deg, dtype=float), np.asarray(dec_deg, dtype=float)
    import astropy.units as u
    from astropy.coordinates import SkyCoord

    galactic = SkyCoord(ra=np.asarray(ra_deg) * u.deg, dec=np.asarray(dec_deg) * u.deg, frame="icrs").galactic
    return galactic.l.to_value(u.deg), galactic.b.to_value(u.deg)


def _zone_edges(min_abs_deg: float, frame: str):
    """The curves β = ±min_abs_deg, as (longitude, latitude) in ``frame``."""
    import astropy.units as u
    from astropy.coordinates import SkyCoord

    from polstd.sky import ecliptic_frame

    lon = np.linspace(0.0, 360.0, 361)
    for sign in (1.0, -1.0):
        edge = SkyCoord(
            lon=lon * u.deg,
            lat=np.full_like(lon, sign * min_abs_deg) * u.deg,
            frame=ecliptic_frame(),
        ).icrs
        yield _to_frame(edge.ra.deg, edge.dec.deg, frame)


def _band_of(stars: list[dict[str, Any]]) -> str:
    """The band the entries' classes are predicted in (they say it; a map of no star has none: "—")."""
    return str(stars[0].get("band", "—")) if stars else "—"


def candidates_sky_figure(
    stars: list[dict[str, Any]], frame: str = "icrs", ax=None, min_abs_ecl_lat_deg: float | None = None
):
    """Mollweide map of ``stars`` (the entries of ``GET /api/v1/stars``) by class, and the edges of the
    |β| > cut zone (default: the selection's cut).  ``ax``: a Mollweide axes of the caller's figure."""
    from polstd.catalog.selection import DEFAULT_OPTIONS

    if frame not in FRAMES:
        raise InputError(f"choose icrs or galactic, got {frame!r}", field="frame")
    cut = (
        DEFAULT_OPTIONS["ecliptic_latitude"]["min_abs_deg"]
        if min_abs_ecl_lat_deg is None
        else min_abs_ecl_lat_deg
    )
    if ax is None:
        figure, _ = figure_and_axes(None, figsize=(8.0, 4.4))
        figure.clear()
        ax = figure.add_subplot(projection="mollweide")
    figure = ax.figure
    for cls, (color, label) in _CLASS_STYLE.items():
        chosen = [s for s in stars if s.get("class") == cls]
        if chosen:
            lon, lat = _to_frame([s["ra_deg"] for s in chosen], [s["dec_deg"] for s in chosen], frame)
            ax.scatter(
                _wrap(lon), np.deg2rad(lat), s=6, color=color, label=f"{label} ({len(chosen)})", zorder=3
            )
    for k, (lon, lat) in enumerate(_zone_edges(cut, frame)):
        x, y = _wrap(lon), np.deg2rad(lat)
        breaks = np.flatnonzero(np.abs(np.diff(x)) > np.pi) + 1  # where the curve crosses the map's edge
        ax.plot(
            np.insert(x, breaks, np.nan),
            np.insert(y, breaks, np.nan),
            color="k",
            lw=1.0,
            ls="--",
            label=f"|β| = {cut:g}° (the selection's cut)" if k == 0 else None,
        )
    ax.set_xticklabels([f"{int(t)}°" for t in (150, 120, 90, 60, 30, 0, 330, 300, 270, 240, 210)], fontsize=7)
    ax.grid(True, lw=0.3)
    ax.set_title(
        f"Candidates ({'ICRS RA, Dec' if frame == 'icrs' else 'Galactic l, b'}); class by the Band "
        f"{_band_of(stars)} prediction",
        fontsize=9,
        pad=14,  # clear of the +75° latitude label at the top of the map
    )
    if figure.get_layout_engine() is not None:  # polstd's own figure: the layout makes room below the map
        figure.legend(loc="outside lower center", ncols=3, fontsize=7, frameon=False)
    else:  # the caller's axes: inside, at the bottom of the map
        ax.legend(loc="lower center", ncols=3, fontsize=7, frameon=False)
    return figure
