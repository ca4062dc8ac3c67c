"""Trustworthy calibrator values (issue 10): star identity, values pinned with provenance, honest errors.

Each test names the finding it guards.  Database tests run on SQLite and PostgreSQL (``db_url``).
"""

import datetime as dt
import json
import re

import numpy as np
import pytest
from helpers import set_create_args
from honir_generator import TrueStar, night_rows, write_rows
from sqlalchemy import text

from polstd.budget.engine import Calibrator, ErrorSwitches, draw_errors, lpf_error
from polstd.catalog.identifiers import display_identifier, normalize_identifier
from polstd.db import UnitOfWork, ensure_ready, make_engine
from polstd.db.migrate import upgrade
from polstd.errors import InputError, NotFoundError
from polstd.observing.periods import CGI_PERIOD_END, date_range
from polstd.services.measurement_ingest import ingest_measurements
from polstd.services.night_ingest import ingest_night

# ---- 1. star identity ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "typed, canonical",
    [
        ("HD204827", "HD 204827"),
        ("hd 204827", "HD 204827"),
        ("HDE 283812", "HD 283812"),
        ("HD 098143", "HD 98143"),
        ("HIP106059", "HIP 106059"),
        ("TYC 3963-00164-1", "TYC 3963-164-1"),
        ("CD-75 00527", "CD-75 527"),
        ("BD+58 2272", "BD+58 2272"),
        ("bd +58 2272", "BD+58 2272"),
        ("V* HD 204827", "HD 204827"),
        ("  Glass   C ", "Glass C"),
        ("Gaia DR3 1234", "Gaia DR3 1234"),
    ],
)
def test_names_as_astronomers_type_them(typed, canonical):
    assert normalize_identifier(typed) == normalize_identifier(canonical)
    assert display_identifier(typed) == canonical


def test_a_name_that_matches_nothing_gets_did_you_mean(ready_engine, cli):
    with UnitOfWork(ready_engine) as uow, pytest.raises(NotFoundError, match="did you mean HD 98143"):
        uow.stars.get("HD 98144")
    assert cli("sets").exit_code == 0
    out = cli("star", "HD 98144")
    assert out.exit_code == 1 and "did you mean HD 98143" in out.stderr
    assert cli("star", "hd098143").exit_code == 0


def _measurements(tmp_path, name, rows):
    path = tmp_path / name
    path.write_text("star,ra,dec,filter,p,p_err,pa,pa_err,reference,epoch\n" + "\n".join(rows) + "\n")
    return path


def test_measurement_ingest_never_merges_contradicting_identifiers(ready_engine, tmp_path):
    ingest_measurements(
        UnitOfWork(ready_engine),
        _measurements(tmp_path, "a.csv", ["HD 1,10.0,-70.0,V,2.0,0.05,10.0,0.7,A 2020,"]),
    )
    # HD 2 is 1″ away: within the match radius, but another HD number is another star.
    report = ingest_measurements(
        UnitOfWork(ready_engine),
        _measurements(
            tmp_path,
            "b.csv",
            [
                "HD 2,10.0,-69.99972,V,3.0,0.05,50.0,0.5,B 2021,",
                "Other name,10.0,-70.0001,R,2.1,0.05,10.0,0.7,B 2021,",
            ],
        ),
    )
    assert report.new_stars == ["HD 2"]
    with UnitOfWork(ready_engine) as uow:
        assert uow.stars.get("HD 1").id != uow.stars.get("HD 2").id
        assert uow.stars.get("Other name").id == uow.stars.get("HD 1").id  # a new name does join by position


def test_honir_ingest_never_merges_contradicting_identifiers(ready_engine, tmp_path):
    ingest_measurements(
        UnitOfWork(ready_engine),
        _measurements(tmp_path, "a.csv", ["HD 1,10.0,-70.0,V,2.0,0.05,10.0,0.7,A 2020,"]),
    )
    star = TrueStar("HD 2", 10.0, -69.99972, {"V": (2.0, 1.0), "R": (2.0, 1.0), "I": (1.8, 0.9)})
    path = tmp_path / "night.csv"
    write_rows(path, night_rows([star], dt.datetime(2026, 12, 1, 11, 0), np.random.default_rng(1)))
    report = ingest_night(UnitOfWork(ready_engine), path, create_unknown=True)
    assert report.new_stars == ["HD 2"]


def _at_revision_0002_with_heiles_names(url):
    engine = make_engine(url)
    upgrade(engine, "0002")
    now = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
    with engine.begin() as connection:
        connection.execute(
            text("INSERT INTO sources (kind, name, ingested_at) VALUES ('literature', 'Heiles 2000', :t)"),
            {"t": now},
        )
        source_id = connection.execute(text("SELECT id FROM sources WHERE name = 'Heiles 2000'")).scalar_one()
        for name, others in (
            ("BD+58 22720", ["HD 204827", "BD+58 22720"]),
            ("HD 1", ["HD 1", "CPD-59 686000"]),
            ("HD098143x", ["HD098143x"]),
        ):
            connection.execute(
                text(
                    "INSERT INTO stars (name, ra_deg, dec_deg, created_at, updated_at) "
                    "VALUES (:n, 1.0, 2.0, :t, :t)"
                ),
                {"n": name, "t": now},
            )
            star_id = connection.execute(
                text("SELECT id FROM stars WHERE name = :n"), {"n": name}
            ).scalar_one()
            for other in others:
                connection.execute(
                    text("INSERT INTO identifiers (star_id, name, normalized) VALUES (:s, :n, :k)"),
                    {"s": star_id, "n": other, "k": " ".join(other.split()).casefold()},
                )
            connection.execute(
                text(
                    "INSERT INTO measurements (star_id, source_id, filter_name, p, p_err, pa, kind, "
                    "flags) VALUES (:s, :src, 'V', 1.0, 0.1, 10.0, 'single', '')"
                ),
                {"s": star_id, "src": source_id},
            )
    return engine


def test_migration_0003_repairs_heiles_bd_numbers(db_url):
    engine = _at_revision_0002_with_heiles_names(db_url)
    upgrade(engine)
    ensure_ready(engine)
    with UnitOfWork(engine) as uow:
        star = uow.stars.get("BD+58 2272")  # was BD+58 22720: ten times too large
        assert star.name == "BD+58 2272" and set(star.identifiers) == {"HD 204827", "BD+58 2272"}
        assert uow.stars.find("BD+58 22720") is None
        assert set(uow.stars.get("HD 1").identifiers) == {"HD 1"}  # six-digit float noise removed
        assert uow.stars.get("HD 98143x").name == "HD098143x"  # renormalized: leading zeros do not matter
    engine.dispose()


# ---- 2. values pinned, with provenance -----------------------------------------------------------------------


def _honir_night_of(cli, tmp_path, name, qu, day, file_name):
    """A HONIR night of one catalog star (identity constants: no HONIR constants are stored)."""
    star = json.loads(cli("star", name, "--json").stdout)
    true = TrueStar(name, star["ra"], star["dec"], {b: qu for b in ("V", "R", "I")})
    path = tmp_path / file_name
    write_rows(path, night_rows([true], dt.datetime(2026, 12, day, 11, 0), np.random.default_rng(day)))
    out = cli("ingest", "honir", str(path))
    assert out.exit_code == 0, out.stderr
    return out


def _total(report) -> float:
    return report["total"]["rmse_pp"]


def test_built_in_sets_do_not_drift_and_user_sets_show_what_changed(cli, tmp_path):
    published = json.loads(cli("budget", "fpm", "--band", "1", "-n", "3000", "--json").stdout)
    assert (
        cli(
            *set_create_args("mine", "TYC 3963-164-1", ("TYC 3152-569-1", "Glass C")),
        ).exit_code
        == 0
    )
    saved = json.loads(cli("budget", "mine", "--band", "1", "-n", "3000", "--save", "--json").stdout)
    # One HONIR night, reduced with identity constants, of a polarized fpm member, 2σ-plus from its published value.
    _honir_night_of(cli, tmp_path, "TYC 3152-569-1", (2.0, 2.0), 1, "night1.csv")
    again = json.loads(cli("budget", "fpm", "--band", "1", "-n", "3000", "--json").stdout)
    assert _total(again) == _total(published)  # the built-in set keeps the paper's values
    assert again["config"]["values"] == "published"
    current = json.loads(
        cli("budget", "fpm", "--band", "1", "-n", "3000", "--values", "current", "--json").stdout
    )
    assert _total(current) != _total(published)
    member = next(c for c in current["config"]["calibrators"] if c["star"] == "TYC 3152-569-1")
    assert re.match(r"serkowski fit #\d+", member["origin"]) and member["provenance"]["fit_id"]
    assert member["provenance"]["constants_versions"] == ["identity"]
    # The user set (current values by default) reports the change; its saved run is stale, naming the member.
    shown = cli("set", "show", "mine")
    assert "changed since budget run" in shown.stdout and "TYC 3152-569-1" in shown.stdout
    run = json.loads(cli("budget", "show", str(saved["id"]), "--json").stdout)
    assert run["stale"] and "TYC 3152-569-1" in run["stale_members"][0]["summary"]
    assert "STALE" in cli("budget", "list").stdout
    assert "STALE" in cli("budget", "show", str(saved["id"])).stdout
    # fit:ID is a snapshot (each member's newest fit up to that id): a later night does not move it.
    snapshot = f"fit:{member['provenance']['fit_id']}"
    pinned = json.loads(
        cli("budget", "fpm", "--band", "1", "-n", "3000", "--values", snapshot, "--json").stdout
    )
    assert _total(pinned) == _total(current) and pinned["config"]["values"] == snapshot
    _honir_night_of(cli, tmp_path, "TYC 3152-569-1", (3.0, 0.5), 2, "night2.csv")
    later = json.loads(
        cli("budget", "fpm", "--band", "1", "-n", "3000", "--values", "current", "--json").stdout
    )
    assert _total(later) != _total(current)
    again = json.loads(
        cli("budget", "fpm", "--band", "1", "-n", "3000", "--values", snapshot, "--json").stdout
    )
    assert _total(again) == _total(pinned)


def test_corgidrp_export_refuses_uncalibrated_values_and_carries_provenance(cli, tmp_path):
    assert cli("sets").exit_code == 0
    _honir_night_of(cli, tmp_path, "TYC 3152-569-1", (2.0, 2.0), 1, "night1.csv")
    out = tmp_path / "stars.csv"
    refused = cli("export", "corgidrp", str(out), "--band", "1", "--values", "current")
    assert refused.exit_code == 1 and "--allow-uncalibrated" in refused.stderr and not out.exists()
    assert (
        cli(
            "export", "corgidrp", str(out), "--band", "1", "--values", "current", "--allow-uncalibrated"
        ).exit_code
        == 0
    )
    written = out.read_text()
    assert "identity" in written and re.search(r"fit #?\d+", written) and "values current" in written
    assert cli("export", "corgidrp", str(out), "--band", "1").exit_code == 1  # exists: --overwrite needed
    assert cli("export", "corgidrp", str(out), "--band", "1", "--overwrite").exit_code == 0
    import pandas as pd

    table = pd.read_csv(out, skipinitialspace=True, comment=None)  # corgidrp's reader
    assert list(table.columns[:5]) == ["TARGET", "P", "P_err", "PA", "PA_err"]


def test_set_create_checks_every_member_role(cli):
    assert cli("sets").exit_code == 0
    out = cli(
        *set_create_args("wrong", "Glass C", ("TYC 3963-164-1", "TYC 3152-569-1")),
    )
    assert out.exit_code == 1
    assert "Glass C is polarized in Band 1" in out.stderr and "TYC 3963-164-1 is weak in Band 1" in out.stderr


# ---- 3. prediction errors that cover the truth ---------------------------------------------------------------


def _star_json(cli, name):
    out = cli("star", name, "--json")
    assert out.exit_code == 0, out.stderr
    return json.loads(out.stdout)


def _prediction(details, band):
    return details["fit"]["predictions"][band]


def test_zero_polarization_keeps_an_error_and_pa_errors_are_capped(cli, tmp_path):
    path = _measurements(
        tmp_path,
        "zero.csv",
        [
            "Zero Star,30.0,-75.0,V,0.0,0.1,0.0,,Z 2020,",
            "Zero Star,,,R,0.0,0.1,0.0,,Z 2020,",
            "Zero Star,,,I,0.0,0.1,0.0,,Z 2020,",
        ],
    )
    assert cli("ingest", "measurements", str(path)).exit_code == 0
    details = _star_json(cli, "Zero Star")
    band1 = _prediction(details, "1")
    assert band1["p_err"] > 0.05  # not 0.000 ± 0.000
    assert band1["pa_err"] <= 90.0
    assert all(m["pa_err"] <= 90.0 for m in details["measurements"])


def test_poor_fits_are_flagged_and_shown(cli, tmp_path):
    path = _measurements(
        tmp_path,
        "poor.csv",
        [
            "Twisty,30.0,-75.0,B,3.0,0.03,10.0,0.3,T 2020,",
            "Twisty,,,V,3.0,0.03,40.0,0.3,T 2020,",
            "Twisty,,,R,3.0,0.03,70.0,0.3,T 2020,",
            "Twisty,,,I,3.0,0.03,100.0,0.3,T 2020,",
        ],
    )
    assert cli("ingest", "measurements", str(path)).exit_code == 0
    details = _star_json(cli, "Twisty")
    assert "poor_fit" in details["fit"]["flags"] and details["fit"]["chi2_red"] > 3
    assert "poor_fit" in cli("star", "Twisty").stdout


def test_variable_stars_are_flagged_and_their_errors_include_the_excess(cli, tmp_path):
    rows = [
        "Steady,40.0,-70.0,V,3.00,0.03,10.0,0.3,S 2020,2020-01-01",
        "Steady,,,V,3.02,0.03,10.0,0.3,S 2021,2021-01-01",
        "Steady,,,R,2.9,0.03,10.0,0.3,S 2020,2020-01-01",
        "Steady,,,I,2.6,0.03,10.0,0.3,S 2020,2020-01-01",
        "Flicker,50.0,-70.0,V,3.00,0.03,10.0,0.3,F 2020,2020-01-01",
        "Flicker,,,V,3.60,0.03,10.0,0.3,F 2021,2021-01-01",
        "Flicker,,,R,2.9,0.03,10.0,0.3,F 2020,2020-01-01",
        "Flicker,,,I,2.6,0.03,10.0,0.3,F 2020,2020-01-01",
    ]
    assert cli("ingest", "measurements", str(_measurements(tmp_path, "epochs.csv", rows))).exit_code == 0
    steady, flicker = _star_json(cli, "Steady"), _star_json(cli, "Flicker")
    assert "variable" not in steady["fit"]["flags"] and "variable" in flicker["fit"]["flags"]
    assert _prediction(flicker, "1")["p_err"] > 2 * _prediction(steady, "1")["p_err"]
    assert flicker["fit"]["provenance"]["variable"].startswith("V: 2 epochs inconsistent")
    # A T Tauri star is flagged by its object type.
    glass = _measurements(
        tmp_path,
        "glass.csv",
        [
            "Glass C,,,V,6.9,0.1,127.0,0.5,J 2021,",
            "Glass C,,,R,6.8,0.1,126.5,0.5,J 2021,",
            "Glass C,,,I,6.1,0.1,127.5,0.5,J 2021,",
        ],
    )
    assert cli("ingest", "measurements", str(glass)).exit_code == 0
    assert "object type TTauri*" in _star_json(cli, "Glass C")["fit"]["provenance"]["variable"]


def test_the_weak_star_is_drawn_isotropically_in_q_u():
    from polstd.budget.engine import BudgetInputs, qu_perturbed
    from polstd.budget.geometry import choose_nominal_roll
    from polstd.polarimetry.mueller import resolve_mueller

    rng = np.random.default_rng(5)
    z = rng.standard_normal((2, 200_000))
    p, pa = qu_perturbed(0.0, 0.0, 0.1 * z[0], 0.1 * z[1])
    q, u = p * np.cos(np.deg2rad(2 * pa)), p * np.sin(np.deg2rad(2 * pa))
    assert np.std(q) == pytest.approx(0.1, rel=0.01) and np.std(u) == pytest.approx(0.1, rel=0.01)
    assert np.mean(p) == pytest.approx(0.1 * np.sqrt(np.pi / 2), rel=0.01)  # Rayleigh, not a zero-width p
    # At p = 0 the weak star's "PA" term is a real (q, u) error: it used to be exactly zero.
    cals = (
        Calibrator("w", "weak", 0.0, 0.1, 0.0, 90.0),
        Calibrator("a", "polarized", 3.0, 0.1, 20.0, 1.0),
        Calibrator("b", "polarized", 5.0, 0.1, 70.0, 1.0),
    )
    mueller = resolve_mueller("identity", 1).matrix
    rolls = choose_nominal_roll(
        np.array([0.0, 0.03, 0.05]), [c.pa_deg for c in cals], [False, True, True], (-15.0, 15.0), mueller
    )
    inputs = BudgetInputs(cals, mueller, rolls.rolls_deg, weak_as_measured=True)
    switches = ErrorSwitches(calibrator_pa=(True, False, False))
    dp = lpf_error(inputs, draw_errors(inputs, switches, 4000, np.random.default_rng(1)))
    assert np.sqrt(np.mean(dp**2)) > 1e-4


# ---- 4. smaller defects ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "row, message",
    [
        ("Big,10.0,-70.0,V,120.0,0.1,10.0,0.5,X,", "above 100"),
    ],
)
def test_impossible_polarization_is_refused(ready_engine, tmp_path, row, message):
    with pytest.raises(InputError, match=message):
        ingest_measurements(UnitOfWork(ready_engine), _measurements(tmp_path, "big.csv", [row]))


def test_fractions_read_as_percent_are_refused_naming_the_option(ready_engine, tmp_path):
    path = _measurements(
        tmp_path,
        "fractions.csv",
        ["F1,10.0,-70.0,V,0.031,0.001,10.0,0.5,X,", "F2,11.0,-70.0,V,0.045,0.002,20.0,0.5,X,"],
    )
    with pytest.raises(InputError, match="--p-unit"):
        ingest_measurements(UnitOfWork(ready_engine), path)
    report = ingest_measurements(UnitOfWork(ready_engine), path, p_unit="fraction")
    assert report.measurements == 2


def test_a_string_in_a_selection_file_is_a_clear_error(cli, tmp_path):
    assert cli("sets").exit_code == 0
    criteria = tmp_path / "cuts.toml"
    criteria.write_text('[[cut]]\nname = "ruwe"\nmax = "1.2"\n')
    out = cli("select", "--criteria", str(criteria))
    assert (
        out.exit_code == 1
        and "Traceback" not in out.stderr
        and "max" in out.stderr
        and "number" in out.stderr
    )


def test_select_help_keeps_the_toml_syntax_and_lists_the_cuts(cli):
    out = cli("select", "--help").stdout
    assert "[[cut]]" in out
    for cut in ("ecliptic_latitude", "gaia_g_max", "no_bright_neighbour", "ruwe", "not_variable"):
        assert cut in out


def test_the_cgi_period_ends_on_2028_04_30():
    assert CGI_PERIOD_END == dt.date(2028, 4, 30)
    assert date_range() == (dt.date(2026, 10, 30), dt.date(2028, 4, 30))
