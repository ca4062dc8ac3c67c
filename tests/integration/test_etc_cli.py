"""``polstd etc`` and ``Catalog.etc``: catalog stars, the V fallback, strict JSON and one-line refusals."""

from __future__ import annotations

import json

import pytest

from polstd import Catalog

REQUIRED_KEYS = {
    "rate_e_per_s_per_channel",
    "peak_e_per_pixel_per_s",
    "frame_time_s",
    "frames",
    "em_gain",
    "mode",
    "exposure_s",
    "wall_s",
    "visit_wall_s",
    "noise_pct",
    "sources",
}


def test_etc_json_for_a_catalog_star_has_every_field_and_its_sources(cli):
    result = cli("etc", "TYC 3152-569-1", "--band", "1", "--noise", "0.33", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    assert REQUIRED_KEYS <= set(data)
    assert data["v_source"] == "V from the catalog" and data["noise_pct"] <= 0.33
    assert data["mode"] in ("analog", "photon_counting") and data["frames"] % 9 == 0
    assert data["visit_wall_s"] == pytest.approx(sum(p["wall_s"] for p in data["prisms"]))
    assert any(s.get("commit", "").startswith("f7a5f75") for s in data["sources"])


def test_etc_for_a_magnitude_and_the_exposure_goal(cli):
    result = cli(
        "etc", "--vmag", "7", "--sptype", "G0V", "--band", "4", "--scenario", "nd", "--exposure-s", "300"
    )
    assert result.exit_code == 0, result.output
    assert "visit (both prisms)" in result.stdout and "ND225" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("--vmag", "5", "--band", "1", "--noise", "0.1"),
            "error: --scenario: V = 5.00 in Band 1 (fpm) saturates",
        ),
        (
            ("--vmag", "7", "--band", "2", "--noise", "0.1"),
            "error: --band: the exposure model covers Bands 1 and 4",
        ),
        (("--vmag", "7", "--noise", "0.1", "--snr", "300"), "exactly one goal"),
        (("--vmag", "7", "--exposure-s", "100", "--frames", "10"), "error: --frames: a 3x3-dithered visit"),
        (
            ("--vmag", "7", "--noise", "0.1", "--throughput-scale", "9"),
            "error: --throughput-scale: must be within",
        ),
        (("Nonexistent star", "--noise", "1"), "no star called 'Nonexistent star'"),
        (("--noise", "1"), "give a catalog STAR or --vmag V"),
    ],
)
def test_etc_refusals_are_one_line_and_exit_1(cli, args, message):
    result = cli("etc", *args)
    assert result.exit_code == 1
    assert message in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1


def test_catalog_etc_falls_back_to_gaia_when_a_star_has_no_v(ready_sqlite_url):
    from sqlalchemy import create_engine, text

    engine = create_engine(ready_sqlite_url)
    with engine.begin() as connection:
        connection.execute(
            text("UPDATE stars SET v_mag = NULL, gaia_g = 11.2, bp_rp = 0.9 WHERE name = 'TYC 3152-569-1'")
        )
    engine.dispose()
    with Catalog(ready_sqlite_url) as catalog:
        result = catalog.etc("TYC 3152-569-1", band=1, noise_pct=0.33)
        assert result.star.v_source.startswith("V from Gaia G 11.20, BP-RP 0.90")
        assert result.star.v_mag == pytest.approx(
            11.2 - (-0.02704 + 0.01424 * 0.9 - 0.2156 * 0.81 + 0.01426 * 0.729)
        )
        by_vmag = catalog.etc(vmag=result.star.v_mag, band=1, noise_pct=0.33)
        assert by_vmag.prisms[0].flux.rate_e_per_s == pytest.approx(
            result.prisms[0].flux.rate_e_per_s, rel=0.05
        )
