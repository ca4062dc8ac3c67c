"""Positions on the sky: unit vectors, separations, position angles and ecliptic latitudes (ICRS degrees).

Ecliptic latitudes are in the barycentric true ecliptic and equinox of
J2000.0 (:func:`ecliptic_frame`): for stars the
observer's position does not matter, and the mean ecliptic of J2000 differs
from it by at most the nutation in obliquity (~9″).  Everything is vectorized.
"""

from __future__ import annotations

import numpy as np

from polstd.arraytypes import Values

__all__ = [
    "angular_separation_arcsec",
    "ecliptic_frame",
    "ecliptic_latitude",
    "position_angle_deg",
    "propagate_proper_motion",
    "unit_vectors",
]


def unit_vectors(ra_deg: Values, dec_deg: Values) -> np.ndarray:
    """Unit vectors (..., 3) of ICRS positions."""
    ra, dec = np.deg2rad(np.asarray(ra_deg, dtype=float)), np.deg2rad(np.asarray(dec_deg, dtype=float))
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)


def _radians(*values) -> list[np.ndarray]:
    return [np.deg2rad(np.asarray(x, dtype=float)) for x in values]


def angular_separation_arcsec(ra1, dec1, ra2, dec2) -> np.ndarray:
    """Great-circle separation (arcsec) between positions in degrees (astropy's Vincenty formula; broadcasting).

    Parameters
    ----------
    ra1, dec1, ra2, dec2
        ICRS positions, degrees.

    Returns
    -------
    numpy.ndarray
        Separations, arcsec.
    """
    from astropy.coordinates import angular_separation

    return np.rad2deg(angular_separation(*_radians(ra1, dec1, ra2, dec2))) * 3600.0


def position_angle_deg(ra1, dec1, ra2, dec2) -> np.ndarray:
    """Position angle (east of north, [0, 360)) of point 2 as seen from point 1 (astropy's; broadcasting).

    Parameters
    ----------
    ra1, dec1, ra2, dec2
        ICRS positions, degrees.

    Returns
    -------
    numpy.ndarray
        Position angles, degrees.
    """
    from astropy.coordinates import position_angle

    return np.mod(np.rad2deg(np.asarray(position_angle(*_radians(ra1, dec1, ra2, dec2)))), 360.0)


def ecliptic_frame():
    """The barycentric true ecliptic and equinox of J2000.0 (TT), the frame of every ecliptic latitude.

    The equinox is given as a number: astropy reads the string ``"J2000"`` by trying its time formats in
    turn, and the exceptions it catches on the way keep the callers' frames (an ingest's records) in
    reference cycles until the cyclic collector runs: 0.2 s of collection after a catalog ingest."""
    from astropy.coordinates import BarycentricTrueEcliptic
    from astropy.time import Time

    return BarycentricTrueEcliptic(equinox=Time(2000.0, format="jyear", scale="tt"))


def ecliptic_latitude(ra_deg: Values, dec_deg: Values) -> np.ndarray:
    """Ecliptic latitude β (degrees) of ICRS positions, vectorized."""
    from astropy import units as u
    from astropy.coordinates import SkyCoord

    coords = SkyCoord(
        ra=np.asarray(ra_deg, dtype=float) * u.deg, dec=np.asarray(dec_deg, dtype=float) * u.deg, frame="icrs"
    )
    return coords.transform_to(ecliptic_frame()).lat.to_value(u.deg)


def propagate_proper_motion(
    ra_deg: Values, dec_deg: Values, pmra_mas_yr: Values, pmdec_mas_yr: Values, years: Values
) -> tuple[np.ndarray, np.ndarray]:
    """Positions moved by their proper motion (μα* = μα cos δ and μδ, mas/yr) over ``years``.

    The motion is applied along the local east and north unit vectors and the
    result renormalized, which stays exact to first order at the poles (a
    linear step in RA does not).  Kept instead of ``SkyCoord.apply_space_motion``, which needs a distance
    and a radial velocity for every star (most catalog stars have neither) and turns a NaN proper motion into
    a NaN position.  NaN proper motions leave the position as it
    is; parallax and radial velocity are ignored (sub-mas over decades for
    the stars polstd handles).
    """
    ra_deg, dec_deg = np.asarray(ra_deg, dtype=float), np.asarray(dec_deg, dtype=float)
    ra, dec = np.deg2rad(ra_deg), np.deg2rad(dec_deg)
    mas_to_rad = np.deg2rad(1.0 / 3.6e6)
    dt = np.asarray(years, dtype=float)
    d_east = np.nan_to_num(np.asarray(pmra_mas_yr, dtype=float)) * mas_to_rad * dt
    d_north = np.nan_to_num(np.asarray(pmdec_mas_yr, dtype=float)) * mas_to_rad * dt
    position = unit_vectors(ra_deg, dec_deg)
    east = np.stack([-np.sin(ra), np.cos(ra), np.zeros_like(ra)], axis=-1)
    north = np.stack([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)], axis=-1)
    moved = position + d_east[..., None] * east + d_north[..., None] * north
    moved /= np.linalg.norm(moved, axis=-1, keepdims=True)
    new_ra = np.mod(np.rad2deg(np.arctan2(moved[..., 1], moved[..., 0])), 360.0)
    new_dec = np.rad2deg(np.arcsin(np.clip(moved[..., 2], -1.0, 1.0)))
    still = (d_east == 0) & (d_north == 0)  # returned exactly as given, not through the unit vectors
    return np.where(still, ra_deg, new_ra), np.where(still, dec_deg, new_dec)
