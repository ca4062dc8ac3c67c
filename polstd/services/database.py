"""Opening the catalog database for a command."""

from __future__ import annotations

from dataclasses import dataclass

from polstd.db import current_revision, ensure_ready, head_revision, make_engine, resolve_database_url


@dataclass(frozen=True)
class DatabaseStatus:
    """Where the database is and at which revision."""

    url: str
    revision: str | None
    head: str
    created: bool


def open_catalog(url: str | None = None):
    """An engine on a ready database: a new one is migrated to head (with the built-in data).

    Returns the engine and whether the database was created now.
    """
    engine = make_engine(url)
    created = ensure_ready(engine)
    return engine, created


def database_status(engine) -> DatabaseStatus:
    """The URL (password hidden), revision and head of ``engine``'s database."""
    return DatabaseStatus(url=engine.url.render_as_string(hide_password=True), revision=current_revision(engine),
                          head=head_revision(engine), created=False)


def display_url(url: str | None) -> str:
    """The URL a command would use, for messages."""
    return resolve_database_url(url)
