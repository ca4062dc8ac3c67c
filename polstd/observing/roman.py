"""When Roman can point at a star, and at which roll (pure, vectorized over stars and dates).

* **Sun angle**: the angle between the target and the Sun as seen from the
  observatory, required in [54°, 126°].  We use the geocentric Sun direction:
  the Earth–Sun L2 point lies on the Sun–Earth line, so the Sun's direction from
  L2 is the same to far better than 1′ (the halo-orbit excursions are ignored).
  Targets at ecliptic |β| > 54° are then visible all year (the Sun stays on the
  ecliptic): the continuous viewing zones.
* **Roll**: at nominal roll the solar array faces the Sun.  polstd defines the
  nominal roll φ_nom of the instrument reference axis on the sky as the
  position angle (east of north) of the Sun at the target plus a constant
  ``axis_offset_deg`` between the observatory axes and the CGI polarization
  axes (a configuration value, 0 until the project supplies it).  The allowed
  range is φ_nom ± 15°.  ``polstd budget`` uses θ' = θ − φ.

Angles in degrees; times as astropy Time (UTC) or Julian dates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from polstd.sky import position_angle_deg, unit_vectors

SUN_ANGLE_RANGE_DEG = (54.0, 126.0)
ROLL_HALF_RANGE_DEG = 15.0
EDGE_BISECTIONS = 8  # one day / 2⁸ ≈ 5.6 minutes: edges to better than an hour


def sun_vectors(times) -> np.ndarray:
    """Geocentric unit vectors (n, 3) towards the Sun (GCRS axes = ICRS axes) at astropy ``times``."""
    from astropy.coordinates import get_body

    from polstd.offline import offline_astropy

    with offline_astropy():
        sun = get_body("sun", times)
        xyz = np.asarray(sun.cartesian.xyz.value, dtype=float).T
    return xyz / np.linalg.norm(xyz, axis=1, keepdims=True)


def sun_angle_deg(star_vectors: np.ndarray, suns: np.ndarray) -> np.ndarray:
    """Sun angle (stars, dates) in degrees."""
    return np.rad2deg(np.arccos(np.clip(star_vectors @ suns.T, -1.0, 1.0)))


def nominal_roll_deg(ra_deg, dec_deg, suns: np.ndarray, axis_offset_deg: float = 0.0) -> np.ndarray:
    """Nominal roll (stars, dates): the Sun's position angle at the target plus the axis offset, [0, 360)."""
    sun_ra = np.rad2deg(np.arctan2(suns[:, 1], suns[:, 0]))
    sun_dec = np.rad2deg(np.arcsin(np.clip(suns[:, 2], -1, 1)))
    pa = position_angle_deg(
        np.asarray(ra_deg, dtype=float)[..., None],
        np.asarray(dec_deg, dtype=float)[..., None],
        sun_ra,
        sun_dec,
    )
    return np.mod(pa + axis_offset_deg, 360.0)


@dataclass
class RomanWindows:
    """Visibility of stars over a date grid.

    Attributes
    ----------
    jd
        The sample times (Julian dates, UTC), shape (n_dates,).
    sun_angle
        Sun angle (n_stars, n_dates), degrees.
    visible
        Whether each sample is within the Sun-angle range.
    windows
        Per star, the visible intervals [(start_jd, end_jd)] with edges refined to
        ``EDGE_BISECTIONS`` halvings of the sampling step.
    """

    jd: np.ndarray
    sun_angle: np.ndarray
    visible: np.ndarray
    windows: list[list[tuple[float, float]]] = field(default_factory=list)

    @property
    def fraction_visible(self) -> np.ndarray:
        return self.visible.mean(axis=1)

    @property
    def cvz(self) -> np.ndarray:
        """Visible at every sample of the range."""
        return np.asarray(self.visible.all(axis=1))


def _interpolated_suns(jd_grid: np.ndarray, suns: np.ndarray, jd: np.ndarray) -> np.ndarray:
    """Sun vectors at arbitrary times by linear interpolation between the grid samples (renormalized)."""
    index = np.clip(np.searchsorted(jd_grid, jd, side="right") - 1, 0, jd_grid.size - 2)
    frac = ((jd - jd_grid[index]) / (jd_grid[index + 1] - jd_grid[index]))[..., None]
    v = suns[index] * (1 - frac) + suns[index + 1] * frac
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def roman_windows(
    ra_deg,
    dec_deg,
    jd: np.ndarray,
    suns: np.ndarray,
    sun_angle_range: tuple[float, float] = SUN_ANGLE_RANGE_DEG,
) -> RomanWindows:
    """Sun angles on the grid and the visibility windows of each star, with refined edges."""
    stars = unit_vectors(ra_deg, dec_deg).reshape(-1, 3)
    angle = sun_angle_deg(stars, suns)
    lo, hi = sun_angle_range
    visible = (angle >= lo) & (angle <= hi)
    # Refine every transition between samples d and d+1 by bisection, all transitions at once.
    star_index, day_index = np.nonzero(visible[:, 1:] != visible[:, :-1])
    left = jd[day_index].copy()
    right = jd[day_index + 1].copy()
    state_left = visible[star_index, day_index]
    for _ in range(EDGE_BISECTIONS):
        middle = 0.5 * (left + right)
        cosines = np.einsum("ij,ij->i", stars[star_index], _interpolated_suns(jd, suns, middle))
        a = np.rad2deg(np.arccos(np.clip(cosines, -1, 1)))
        state = (a >= lo) & (a <= hi)
        same = state == state_left
        left = np.where(same, middle, left)
        right = np.where(same, right, middle)
    edges = 0.5 * (left + right)
    windows: list[list[tuple[float, float]]] = [[] for _ in range(stars.shape[0])]
    order = np.lexsort((edges, star_index))
    start: dict[int, float] = {int(i): float(jd[0]) for i in np.flatnonzero(visible[:, 0])}
    for k in order:
        i = int(star_index[k])
        if state_left[k]:  # visible → not visible: a window closes
            windows[i].append((start.pop(i, float(jd[0])), float(edges[k])))
        else:
            start[i] = float(edges[k])
    for i, begin in start.items():
        windows[i].append((begin, float(jd[-1])))
    return RomanWindows(jd, angle, visible, windows)
