"""Shared fixtures.

* Sockets are refused for the whole session (pytest-socket, see pyproject):
  no test reaches the network.  astropy is kept offline as well.
* ``db_url`` runs a test on SQLite and on PostgreSQL with a new, *empty*
  database.  ``ready_engine`` / ``ready_url`` give a database at the current
  revision with the built-in data: a copy of one template migrated once per
  session (a file copy for SQLite, ``CREATE DATABASE ... TEMPLATE`` for
  PostgreSQL), not a migration per test.  The PostgreSQL server is named by
  ``POLSTD_TEST_POSTGRES_URL`` (``.ci/run`` starts one); without it the
  PostgreSQL cases are skipped, except under CI, where that is an error.
* ``slow`` tests (whole real catalogs) are left out of a plain ``pytest``;
  ``.ci/run`` runs them too (``pytest -m slow``).
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path

import pytest
from astropy.utils import iers
from helpers import cli_on

POSTGRES_ENV = "POLSTD_TEST_POSTGRES_URL"

iers.conf.auto_download = False
iers.conf.auto_max_age = None


def pytest_collection_modifyitems(config, items):
    """Leave out the ``slow`` tests unless a marker expression asks for them."""
    if config.getoption("markexpr"):
        return
    skip = pytest.mark.skip(reason="slow: run with 'pytest -m slow' (.ci/run does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    """A new, empty SQLite database."""
    return f"sqlite:///{tmp_path / 'polstd.sqlite'}"


@pytest.fixture(scope="session")
def sqlite_template(tmp_path_factory) -> Path:
    """A SQLite catalog migrated to head once per session (checkpointed: one self-contained file)."""
    from sqlalchemy import text

    from polstd.db import ensure_ready, make_engine

    path = tmp_path_factory.mktemp("template") / "polstd.sqlite"
    engine = make_engine(f"sqlite:///{path}")
    ensure_ready(engine)
    with engine.connect().execution_options(isolation_level="AUTOCOMMIT") as connection:
        connection.execute(text("PRAGMA wal_checkpoint(TRUNCATE)"))
    engine.dispose()
    return path


@pytest.fixture
def ready_sqlite_url(tmp_path, sqlite_template) -> str:
    """A copy of the migrated SQLite template."""
    target = tmp_path / "polstd.sqlite"
    shutil.copyfile(sqlite_template, target)
    return f"sqlite:///{target}"


def _postgres_admin_url() -> str:
    url = os.environ.get(POSTGRES_ENV)
    if not url:
        if os.environ.get("CI"):
            pytest.fail(f"{POSTGRES_ENV} is not set under CI: the PostgreSQL tests must run")
        pytest.skip(f"{POSTGRES_ENV} is not set: no PostgreSQL server to test against")
    return url


def _create_postgres_database(template: str | None = None) -> str:
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    admin_url = make_url(_postgres_admin_url())
    name = f"polstd_test_{uuid.uuid4().hex[:12]}"
    admin = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(
            text(f'CREATE DATABASE "{name}"' + (f' TEMPLATE "{template}"' if template else ""))
        )
    admin.dispose()
    return name


def _drop_postgres_database(name: str) -> None:
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    admin = create_engine(make_url(_postgres_admin_url()), isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(
            text(f"SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '{name}'")
        )
        connection.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
    admin.dispose()


def _postgres_url(name: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(_postgres_admin_url()).set(database=name).render_as_string(hide_password=False)


@pytest.fixture
def postgres_url():
    """A fresh, empty PostgreSQL database for one test, dropped afterwards."""
    name = _create_postgres_database()
    try:
        yield _postgres_url(name)
    finally:
        _drop_postgres_database(name)


@pytest.fixture(scope="session")
def postgres_template():
    """A PostgreSQL database migrated to head once per session, the template of the ready databases."""
    from polstd.db import ensure_ready, make_engine

    name = _create_postgres_database()
    engine = make_engine(_postgres_url(name))
    ensure_ready(engine)
    engine.dispose()
    try:
        yield name
    finally:
        _drop_postgres_database(name)


@pytest.fixture
def ready_postgres_url(postgres_template):
    """A copy of the migrated PostgreSQL template."""
    name = _create_postgres_database(template=postgres_template)
    try:
        yield _postgres_url(name)
    finally:
        _drop_postgres_database(name)


BACKENDS = ["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)]


@pytest.fixture(params=BACKENDS)
def db_url(request) -> str:
    """The URL of a new, empty database on each supported backend."""
    return request.getfixturevalue("sqlite_url" if request.param == "sqlite" else "postgres_url")


@pytest.fixture(params=BACKENDS)
def ready_url(request) -> str:
    """The URL of a database at the current revision, with the built-in data, on each backend."""
    return request.getfixturevalue("ready_sqlite_url" if request.param == "sqlite" else "ready_postgres_url")


@pytest.fixture
def ready_engine(ready_url):
    """An engine on a database at the current revision (with the built-in data)."""
    from polstd.db import ensure_ready, make_engine

    engine = make_engine(ready_url)
    ensure_ready(engine)  # a no-op check: the copy is current
    yield engine
    engine.dispose()


@pytest.fixture
def cli(ready_sqlite_url, monkeypatch):
    """Run ``polstd`` in-process on a ready SQLite catalog: ``cli("budget", "fpm", ...)``."""
    return cli_on(ready_sqlite_url, monkeypatch)


@pytest.fixture
def new_cli(sqlite_url, monkeypatch):
    """Run ``polstd`` in-process on a SQLite file that does not exist yet (the first command creates it)."""
    return cli_on(sqlite_url, monkeypatch)
