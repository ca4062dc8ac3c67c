"""polstd's Roman visibility and nominal roll against roman_pointing (../shared/data/roman).

The reference gives, every day at 00:00 UTC from 2026-10-30 to 2028-04-30 and for five stars (four
calibrators and one near the ecliptic), roman_pointing's Sun angle, visibility and the position angles of
the observatory +Z axis and the EXCAM +Y axis at zero roll.  polstd's nominal roll (the Sun's position
angle at the target, axis offset 0) must be the +Z position angle, and its visibility the same.
"""

import csv
from collections import defaultdict

import numpy as np
import pytest
from astropy.time import Time
from helpers import shared_file

from polstd.observing.roman import SUN_ANGLE_RANGE_DEG, nominal_roll_deg, roman_windows, sun_vectors

#: roman_pointing puts the EXCAM +Y axis at the +Z position angle + 150°.
EXCAM_Y_FROM_Z_DEG = 150.0


def _reference() -> dict[str, list[dict[str, str]]]:
    path = shared_file("roman/roman_pointing_reference.csv")
    with path.open(encoding="utf-8") as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    by_star: dict[str, list[dict[str, str]]] = defaultdict(list)
    for row in rows:
        by_star[row["star"]].append(row)
    return by_star


@pytest.fixture(scope="module")
def reference():
    return _reference()


def _column(rows, name) -> np.ndarray:
    return np.array([float(r[name]) for r in rows])


def _wrapped(difference: np.ndarray) -> np.ndarray:
    return (difference + 180.0) % 360.0 - 180.0


def test_the_reference_covers_five_stars_daily(reference):
    assert len(reference) == 5
    assert {len(rows) for rows in reference.values()} == {549}


def test_nominal_roll_is_roman_pointings_plus_z_position_angle_on_every_visible_day(reference):
    for star, rows in reference.items():
        visible = [r for r in rows if r["visible"] == "1"]
        suns = sun_vectors(Time([r["date_utc"] for r in visible], scale="utc"))
        ra, dec = float(visible[0]["ra_deg"]), float(visible[0]["dec_deg"])
        nominal = nominal_roll_deg(ra, dec, suns)
        difference = _wrapped(nominal - _column(visible, "pa_z_deg"))
        assert np.abs(difference).max() < 0.02, star  # 0.01° measured: the Sun from Earth vs from L2
        excam = _wrapped(_column(visible, "pa_excam_y_deg") - _column(visible, "pa_z_deg"))
        assert np.allclose(excam, EXCAM_Y_FROM_Z_DEG, atol=1e-6)


def test_sun_angle_and_visibility_agree_every_day(reference):
    lo, hi = SUN_ANGLE_RANGE_DEG
    for star, rows in reference.items():
        times = Time([r["date_utc"] for r in rows], scale="utc")
        ra, dec = float(rows[0]["ra_deg"]), float(rows[0]["dec_deg"])
        windows = roman_windows(ra, dec, times.jd, sun_vectors(times))
        angle = windows.sun_angle[0]
        assert np.abs(angle - _column(rows, "sun_angle_deg")).max() < 0.01, star
        theirs = np.array([r["visible"] == "1" for r in rows])
        near_edge = (np.abs(angle - lo) < 0.01) | (np.abs(angle - hi) < 0.01)
        assert np.array_equal(windows.visible[0][~near_edge], theirs[~near_edge]), star
    # The near-ecliptic star is visible part of the year only; the calibrators (|β| > 54°) all year.
    assert sum(r["visible"] == "1" for r in reference["Eclip90"]) < 549
    assert all(r["visible"] == "1" for r in reference["Glass C"])
