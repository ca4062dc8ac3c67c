"""Extreme values: an error whose square underflows is refused where it is read (never stored as NaN), and
every ``--json`` output is strict JSON (no NaN, no Infinity), on both backends."""

import json
import math

import numpy as np
import pytest
from helpers import cli_on, table_contents

from polstd.db import make_engine
from polstd.errors import InputError
from polstd.io.polarization_units import MIN_UNCERTAINTY_PCT
from polstd.json_text import strict_json

TINY = "1e-300"


def _reduced_night(tmp_path, q_err: str, u_err: str = "0.05"):
    path = tmp_path / "reduced.csv"
    path.write_text(
        "object,date_obs,band,set,q,q_err,u,u_err,ra,dec\n"
        f"Glass C,2026-12-03T11:00:00,V,1,-1.9,{q_err},-6.3,{u_err},165.798,-77.351\n"
    )
    return path


@pytest.mark.parametrize("field", ["q_err", "u_err"])
def test_a_reduced_honir_error_below_the_floor_is_refused(ready_url, monkeypatch, tmp_path, field):
    cli = cli_on(ready_url, monkeypatch)
    path = _reduced_night(tmp_path, *((TINY, "0.05") if field == "q_err" else ("0.05", TINY)))
    engine = make_engine(ready_url)
    before = table_contents(engine)
    result = cli("ingest", "honir", str(path))
    assert result.exit_code == 1
    assert f"{path}:2: {field}: an uncertainty of 1e-300 % is below 1e-06 %" in result.stderr
    assert table_contents(engine) == before
    engine.dispose()


def test_the_error_floor_is_the_documented_one(ready_sqlite_url, monkeypatch, tmp_path):
    # 10⁻⁶ % is read; a hair below it is not (the rule, not the example, is what is tested).
    cli = cli_on(ready_sqlite_url, monkeypatch)
    assert MIN_UNCERTAINTY_PCT == 1e-6
    below = cli("ingest", "honir", str(_reduced_night(tmp_path, "9.9e-7", "9.9e-7")))
    assert below.exit_code == 1 and "below 1e-06 %" in below.stderr
    at = cli("ingest", "honir", str(_reduced_night(tmp_path, "1e-6", "1e-6")), "--json")
    assert at.exit_code == 0, at.stderr


@pytest.mark.parametrize("rows", [1, 300], ids=["row by row", "a block read column by column"])
def test_a_measurement_error_below_the_floor_is_refused(ready_url, monkeypatch, tmp_path, rows):
    cli = cli_on(ready_url, monkeypatch)
    lines = ["star,ra,dec,filter,p,p_err,pa,pa_err,reference"]
    lines += [f"Star {i},{10 + i * 0.01},10,V,1,0.1,10,2,t" for i in range(rows - 1)]
    lines.append(f"Tiny,20,20,V,1,{TINY},10,2,t")
    path = tmp_path / "m.csv"
    path.write_text("\n".join(lines) + "\n")
    result = cli("ingest", "measurements", str(path))
    assert result.exit_code == 1
    assert f"{path}:{rows + 1}: p_err: an uncertainty of 1e-300 % is below" in result.stderr


def test_strict_json_writes_no_non_finite_number():
    text = strict_json(
        {"a": math.nan, "b": [math.inf, -math.inf, 1.5], "c": np.float64("nan"), "d": np.arange(2)}
    )
    assert json.loads(text) == {"a": None, "b": [None, None, 1.5], "c": None, "d": [0, 1]}
    assert "NaN" not in text and "Infinity" not in text


def test_star_json_is_strict_json(cli):
    result = cli("star", "Glass C", "--json")
    assert result.exit_code == 0
    json.loads(result.stdout, parse_constant=lambda name: pytest.fail(f"{name} in --json output"))


@pytest.mark.parametrize(
    "args, message",
    [
        (("budget", "fpm", "--band", "1", "-n", str(10**12)), "-n: at most 100,000,000 realizations, got"),
        (("budget", "fpm", "--band", "1", "-n", "100000001"), "-n: at most 100,000,000 realizations"),
        (
            ("budget", "fpm", "--band", "1", "--target-pa", ",".join(str(0.01 * i) for i in range(10_000))),
            "--target-pa: at most 1,000 target points (target LPFs × PAs), got 10,000",
        ),
        (
            ("budget", "fpm", "--band", "1", "-n", "1000000", "--target-pa", ",".join(map(str, range(201)))),
            "-n: realizations × target points = 201,000,000 is above 200,000,000 (it would need about 3.4 GB)",
        ),
        (("plan", "run", "fpm", "--band", "1", "--screen-n", str(10**12)), "--screen-n: must be from 1 to"),
        (
            ("set", "suggest", "--scenario", "fpm", "--band", "1", "-n", str(10**12)),
            "-n: at most 100,000,000",
        ),
        (
            ("set", "suggest", "--scenario", "fpm", "--band", "1", "--confirm", "1001"),
            "--confirm: at most 1,000",
        ),
        (("budget", "fpm", "--band", "1", "--workers", "100000"), "--workers: must be from 1 to"),
        (("plan", "run", "fpm", "--band", "1", "--end", "9999-01-01"), "--end: must be between 1950-01-01"),
        (("visibility", "--set", "fpm", "--start", "0001-01-01"), "--start: must be between 1950-01-01"),
        (
            ("visibility", "--set", "fpm", "--start", "2027-01-01", "--end", "2037-01-03"),
            "--end: at most 3653 days after the start",
        ),
    ],
)
def test_every_size_is_bounded_before_any_work(cli, args, message):
    result = cli(*args)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.stderr.strip() == f"error: {message}" or message in result.stderr, result.stderr


def test_the_budget_bounds_are_the_documented_ones():
    from polstd.budget.inputs import BudgetLimits

    limits = BudgetLimits()
    limits.check(100_000_000, 1)
    limits.check(200_000, 1_000)
    for n, points in ((100_000_001, 1), (1, 1_001), (200_001, 1_000)):
        with pytest.raises(InputError):
            limits.check(n, points)


def _one_reduced_set(tmp_path, *, set_number="1", date="2026-12-03T11:00:00"):
    path = tmp_path / "night.csv"
    path.write_text(
        "object,date_obs,band,set,q,q_err,u,u_err,ra,dec\n"
        f"Glass C,{date},V,{set_number},-1.9,0.05,-6.3,0.05,165.798,-77.351\n"
    )
    return path


@pytest.mark.parametrize(
    "cell, message",
    [
        ({"set_number": str(10**23)}, "set: must be from 1 to 2,147,483,647, got 100000000000000000000000"),
        ({"set_number": str(2**31)}, "set: must be from 1 to 2,147,483,647, got 2147483648"),
        ({"set_number": "0"}, "set: must be from 1 to 2,147,483,647, got 0"),
        ({"set_number": "inf"}, "set: not a finite number: 'inf'"),
        ({"date": "0001-01-01T00:00:00"}, "date_obs: must be between 1800-01-01 and 2200-12-31 (UTC)"),
        ({"date": "9999-12-31T23:00:00-05:00"}, "date_obs: must be between 1800-01-01 and 2200-12-31"),
    ],
)
def test_integers_and_dates_beyond_what_both_backends_store_are_one_line(
    ready_url, monkeypatch, tmp_path, cell, message
):
    cli = cli_on(ready_url, monkeypatch)
    path = _one_reduced_set(tmp_path, **cell)
    result = cli("ingest", "honir", str(path))
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.stderr.startswith(f"error: {path}:2: {message}") and result.stderr.count("\n") == 1, (
        result.stderr
    )


def test_a_measurement_epoch_out_of_range_is_one_line(cli, tmp_path):
    path = tmp_path / "m.csv"
    path.write_text(
        "star,ra,dec,filter,p,p_err,pa,pa_err,reference,epoch\nX,10,10,V,1,0.1,10,2,t,0001-01-01\n"
    )
    result = cli("ingest", "measurements", str(path))
    assert result.exit_code == 1 and f"{path}:2: epoch: must be between 1800-01-01" in result.stderr


@pytest.mark.parametrize(
    "command", [("ingest", "measurements"), ("ingest", "honir"), ("ingest", "catalog", "table")]
)
def test_pipes_and_fifos_are_refused_in_one_line_without_waiting(cli, tmp_path, command):
    import os

    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)  # no writer: opening it to read would wait for ever
    result = cli(*command, str(fifo))
    assert result.exit_code == 1
    assert f"{fifo}: is a pipe or a device, not a regular file" in result.stderr


def test_a_binary_file_is_refused_before_it_is_read(cli, tmp_path):
    path = tmp_path / "zeros.csv"
    with open(path, "wb") as handle:  # sparse: 2 GB of NUL bytes that take no disk
        handle.truncate(2 * 2**30)
    result = cli("ingest", "measurements", str(path))
    assert result.exit_code == 1 and f"{path}: is a binary file (NUL bytes from byte 0)" in result.stderr
    utf16 = tmp_path / "utf16.csv"  # UTF-16 (with its byte-order mark) has NUL bytes too, one at a time
    utf16.write_bytes("star,ra,dec,filter,p,p_err,pa\nU16,10,10,V,1,0.1,10\n".encode("utf-16"))
    assert cli("ingest", "measurements", str(utf16)).exit_code == 0


def test_an_explicit_database_in_a_missing_folder_is_refused_and_a_new_one_is_announced(
    tmp_path, monkeypatch
):
    missing = tmp_path / "no" / "such" / "folder" / "catalog.sqlite"
    cli = cli_on(f"sqlite:///{missing}", monkeypatch)
    result = cli("sets")
    assert result.exit_code == 1 and "its folder does not exist" in result.stderr
    assert not (tmp_path / "no").exists()
    new = tmp_path / "new.sqlite"
    cli = cli_on(f"sqlite:///{new}", monkeypatch)
    first = cli("sets")
    assert first.exit_code == 0 and f"created a new catalog at {new}" in first.stderr
    assert "created" not in cli("sets").stderr  # the second command opens it


def test_a_catalogue_number_that_is_not_finite_is_kept_as_written():
    from polstd.catalog.identifiers import survey_identifier

    assert survey_identifier("HD", "inf") == ("HD inf", None)  # an OverflowError traceback before
    assert survey_identifier("HD", "79837.0") == ("HD 79837", None)
