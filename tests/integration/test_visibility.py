"""Visibility: Roman Sun angle, windows and rolls; HONIR grid against astroplan; the budget on dates."""

import json

import numpy as np
import pytest
from astropy import units as u
from astropy.coordinates import SkyCoord, get_body
from astropy.time import Time

from polstd.errors import InputError
from polstd.observing.ground import GroundConstraints, observability_grid, site
from polstd.observing.roman import (
    nominal_roll_deg,
    position_angle_deg,
    roman_windows,
    sun_angle_deg,
    sun_vectors,
    unit_vectors,
)
from polstd.offline import offline_astropy
from polstd.sky import ecliptic_latitude

DAYS = Time("2026-10-30") + np.arange(0, 366) * u.day


@pytest.fixture(scope="module")
def suns():
    return sun_vectors(DAYS)


def test_sun_angle_matches_plain_astropy_separation(suns):
    stars = [(312.955, 59.904), (168.228, -75.870), (83.8, -5.4), (10.0, 0.0)]
    days = [0, 91, 200, 365]
    with offline_astropy():
        for ra, dec in stars:
            for d in days:
                sun = get_body("sun", DAYS[d])
                expected = (
                    SkyCoord(ra * u.deg, dec * u.deg, frame="icrs")
                    .transform_to(sun.frame)
                    .separation(sun)
                    .deg
                )
                ours = sun_angle_deg(unit_vectors(ra, dec)[None], suns[d : d + 1])[0, 0]
                assert ours == pytest.approx(expected, abs=0.02)  # aberration and frame details: < 1.2′


def test_ecliptic_cvz_falls_out(suns):
    rng = np.random.default_rng(5)
    ra, dec = rng.uniform(0, 360, 3000), np.rad2deg(np.arcsin(rng.uniform(-1, 1, 3000)))
    beta = np.abs(ecliptic_latitude(ra, dec))
    windows = roman_windows(ra, dec, DAYS.jd, suns)
    assert np.all(windows.cvz[beta > 54.3])
    assert not np.any(windows.cvz[beta < 53.7])
    assert np.all(windows.fraction_visible[beta > 54.3] == 1.0)


def test_window_edges_are_refined_to_better_than_an_hour(suns):
    ra, dec = 83.8, -5.4  # near the ecliptic: two windows a year
    windows = roman_windows([ra], [dec], DAYS.jd, suns)
    assert len(windows.windows[0]) >= 2
    with offline_astropy():
        for start, end in windows.windows[0]:
            for edge in (start, end):
                if edge in (DAYS.jd[0], DAYS.jd[-1]):
                    continue
                sun = get_body("sun", Time(edge, format="jd"))
                angle = SkyCoord(ra * u.deg, dec * u.deg).transform_to(sun.frame).separation(sun).deg
                # The Sun angle changes by ~1°/day: within an hour of the edge it is within 0.05° of a limit.
                assert min(abs(angle - 54), abs(angle - 126)) < 0.05


def test_nominal_roll_is_the_sun_position_angle(suns):
    sun_ra = np.rad2deg(np.arctan2(suns[10, 1], suns[10, 0]))
    sun_dec = np.rad2deg(np.arcsin(suns[10, 2]))
    star = SkyCoord(300 * u.deg, 60 * u.deg)
    expected = star.position_angle(SkyCoord(sun_ra * u.deg, sun_dec * u.deg)).deg
    assert nominal_roll_deg(300.0, 60.0, suns[10:11])[0] == pytest.approx(expected, abs=1e-6)
    assert nominal_roll_deg(300.0, 60.0, suns[10:11], axis_offset_deg=12.5)[0] == pytest.approx(
        (expected + 12.5) % 360, abs=1e-6
    )
    assert position_angle_deg(0, 0, 0, 10) == pytest.approx(0.0)
    assert position_angle_deg(0, 0, 10, 0) == pytest.approx(90.0)  # east of north


def test_vectorized_ground_grid_agrees_with_astroplan():
    from astroplan import (
        AltitudeConstraint,
        AtNightConstraint,
        FixedTarget,
        MoonSeparationConstraint,
        Observer,
    )

    honir = site("honir")
    times = Time("2027-02-01T00:00") + np.arange(0, 24 * 10) * u.hour
    rng = np.random.default_rng(8)
    ra, dec = rng.uniform(0, 360, 120), rng.uniform(-40, 85, 120)
    grid = observability_grid(ra, dec, times, honir)
    with offline_astropy():
        observer = Observer(location=honir.location, name="honir")
        targets = [FixedTarget(SkyCoord(a * u.deg, d * u.deg)) for a, d in zip(ra, dec, strict=True)]
        constraints = [
            AltitudeConstraint(min=30 * u.deg),
            AtNightConstraint.twilight_astronomical(),
            MoonSeparationConstraint(min=30 * u.deg),
        ]
        reference = np.logical_and.reduce(
            [c(observer, targets, times=times, grid_times_targets=True) for c in constraints]
        )
    assert 0.05 < reference.mean() < 0.5  # a meaningful mix of observable and not
    assert np.mean(reference == grid.observable) >= 0.999


def test_sites_and_airmass():
    assert site("HONIR").latitude_deg == 34.3775 and site("honir").elevation_m == 511
    assert site("-24.6,-70.4,2635").longitude_deg == -70.4
    with pytest.raises(InputError, match="unknown observatory"):
        site("paranal")
    assert GroundConstraints(max_airmass=2.0).altitude_limit_deg == pytest.approx(30.0)


def test_visibility_roll_plan_and_budget_on_dates(cli, tmp_path):
    assert cli("sets").exit_code == 0
    data = json.loads(
        cli(
            "visibility",
            "--set",
            "nd",
            "--start",
            "2027-01-01",
            "--end",
            "2027-06-30",
            "--json",
            "--plot",
            str(tmp_path / "v.png"),
        ).stdout
    )
    assert [s["star"] for s in data["stars"]] == ["HD 175634", "CD-75 527", "HD 98143"]
    assert all(s["cvz"] and s["fraction_visible"] == 1.0 for s in data["stars"])
    assert data["stars"][0]["windows"] == [["2027-01-01T00:00Z", "2027-06-30T00:00Z"]]
    assert (tmp_path / "v.png").read_bytes()[:4] == b"\x89PNG"
    honir = json.loads(
        cli(
            "visibility",
            "TYC 3152-569-1",
            "Glass C",
            "--observatory",
            "honir",
            "--start",
            "2027-06-01",
            "--end",
            "2027-06-10",
            "--json",
        ).stdout
    )
    by_star = {s["star"]: s for s in honir["stars"]}
    assert by_star["Glass C"]["fraction_visible"] == 0.0  # Dec -77°: never above 30° at latitude 34° N
    assert by_star["TYC 3152-569-1"]["mean_hours"] > 2 and by_star["TYC 3152-569-1"]["months_observable"]

    roll = json.loads(cli("roll", "nd", "--start", "2026-11-01", "--end", "2027-10-31", "--json").stdout)
    best = roll["best_separate_days"]
    assert best["condition_number"] < 0.7 * roll["condition_number_shared_roll"]
    before = json.loads(  # one shared roll for every member (the default chooses per member now)
        cli("budget", "nd", "--band", "1", "-n", "20000", "--geometry", "common", "--json").stdout
    )
    after = json.loads(
        cli("budget", "nd", "--band", "1", "-n", "20000", "--json", "--dates", ",".join(best["dates"])).stdout
    )
    assert after["diagnostics"]["condition_number_x"][0] < before["diagnostics"]["condition_number_x"][0]
    assert after["total"]["fraction_beyond_5pp"] < before["total"]["fraction_beyond_5pp"]
    assert after["config"]["member_dates"] == best["dates"]
    one_day = json.loads(
        cli("budget", "fpm", "--band", "1", "-n", "2000", "--json", "--date", "2027-03-01").stdout
    )
    assert len(one_day["config"]["member_rolls_deg"]) == 4
    bad = cli("budget", "nd", "--band", "1", "--date", "2027-13-01")
    assert bad.exit_code == 1 and "not an ISO date" in bad.stderr

    plan = json.loads(
        cli("plan", "honir", "--night", "2027-07-15", "--json", "--save", str(tmp_path / "p.csv")).stdout
    )
    assert plan["scheduled"] and plan["scheduled"][0]["priority"] == 1
    assert {r["star"] for r in plan["scheduled"]} <= {"TYC 3152-569-1", "HD 175634", "TYC 3963-164-1"}
    assert (tmp_path / "p.csv").exists()
    missing = cli("plan", "honir", "--night", "2027-07-15", "--select", "none")
    assert missing.exit_code == 1 and "no saved selection called 'none'" in missing.stderr
