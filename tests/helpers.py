"""Helpers shared by the tests (importable because pytest puts tests/ on sys.path)."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_file(relative: str) -> Path:
    """A file of ../shared/data, or skip the test with the reason (under CI, where the data are there, fail)."""
    path = SHARED_DATA / relative
    if not path.exists():
        message = f"shared data file {path} is absent (the repository's sibling ../shared/data)"
        if os.environ.get("CI"):
            pytest.fail(f"{message}: CI must have it")
        pytest.skip(message)
    return path


def table_contents(engine) -> dict[str, list[tuple]]:
    """Every row of every polstd table, sorted, for before/after comparisons."""
    from sqlalchemy import inspect, text

    contents = {}
    with engine.connect() as connection:
        for table in sorted(inspect(connection).get_table_names()):
            rows = connection.execute(text(f'SELECT * FROM "{table}"')).all()
            contents[table] = sorted(tuple(map(repr, row)) for row in rows)
    return contents


@contextmanager
def tmpfs(folder: Path, size: str = "16m") -> Iterator[Path]:
    """A small tmpfs mounted on ``folder`` (a full disk, a read-only file system), unmounted afterwards; the
    test is skipped with the reason where mounting is not allowed."""
    folder.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.decode().strip() or 'not allowed'})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def fpm_calibrators():
    """The paper's fpm set in Band 1 (published values: weak star first; percent and degrees)."""
    from polstd.budget.inputs import Calibrator

    return (
        Calibrator("TYC 3963-164-1", "weak", 0.098, 0.021, 78.7, 6.5),
        Calibrator("TYC 3152-569-1", "polarized", 4.150, 0.196, 64.9, 0.2),
        Calibrator("Glass C", "polarized", 6.734, 0.126, 126.9, 0.9),
    )


def set_create_args(
    name: str,
    weak: str,
    polarized: tuple[str, ...],
    *,
    scenario: str = "fpm",
    band: int = 1,
    force: bool = False,
) -> tuple[str, ...]:
    """The arguments of ``polstd set create NAME --scenario S --band B --weak W --polarized P ...``."""
    args = ["set", "create", name, "--scenario", scenario, "--band", str(band), "--weak", weak]
    for star in polarized:
        args += ["--polarized", star]
    return (*args, "--force") if force else tuple(args)


def cli_on(url: str, monkeypatch):
    """``invoke(*args)``: ``polstd`` run in-process (CliRunner) on the catalog ``url``."""
    from typer.testing import CliRunner

    from polstd_cli.main import app

    monkeypatch.setenv("POLSTD_DB", url)
    runner = CliRunner()

    def invoke(*args: str):
        return runner.invoke(app, list(args), catch_exceptions=False)

    invoke.url = url
    return invoke
