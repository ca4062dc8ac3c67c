"""What a database URL points at, and the database failures a user can fix, each said in one line.

* A SQLite path is expanded (``~``); ``sqlite://`` and ``:memory:`` are refused (the catalog would vanish
  when the command ends).
* A file that is not a SQLite database is refused before SQLite touches it.
* A file polstd cannot write (a read-only file, folder or file system) is opened read-only — immutable when
  not even SQLite's shared-memory file can be made — so that reads work; a write then says why it cannot.
* A full disk, a read-only database, an unreachable server: one line naming the database and the remedy,
  from the engine's ``handle_error`` hook, so the library and the command line say the same.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.engine import URL

from polstd.errors import DatabaseStateError, InputError

#: The first 16 bytes of every SQLite 3 database file.
SQLITE_HEADER = b"SQLite format 3\x00"


@dataclass(frozen=True)
class SqliteTarget:
    """A SQLite database file and how it can be opened."""

    path: Path
    #: ``rw`` (the normal case), ``ro`` (the file or its folder is not writable), ``immutable`` (not even
    #: the WAL shared-memory file can be created beside it: a read-only file system).
    access: str

    def connect_url(self) -> str:
        """The URL SQLAlchemy opens (a ``file:`` URI with the read-only flags when needed)."""
        if self.access == "rw":
            return f"sqlite:///{self.path}"
        flags = "mode=ro" + ("&immutable=1" if self.access == "immutable" else "")
        return f"sqlite:///file:{self.path}?{flags}&uri=true"


def _writable_folder(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


def sqlite_target(url: URL, *, create_folder: bool = True) -> SqliteTarget:
    """Check a SQLite URL's file and decide how to open it (see the module docstring). A new file's
    missing folders are made only with ``create_folder`` (the default catalog's user data folder): a path
    the user named in a folder that does not exist is a typing error, not a place to make one."""
    database = url.database or ""
    if database in ("", ":memory:") or database.startswith("file::memory:"):
        raise InputError(
            "an in-memory SQLite database vanishes when the command ends; give a file: sqlite:///PATH",
            field="db_url",
        )
    path = Path(database).expanduser().absolute()
    if path.is_dir():
        raise InputError("is a folder, not a database file", file=str(path))
    if path.exists():
        with open(path, "rb") as handle:
            header = handle.read(len(SQLITE_HEADER))
        if header and header != SQLITE_HEADER:
            raise InputError(
                "is not a SQLite database (polstd leaves it untouched); give another --db",
                file=str(path),
            )
        if not os.access(path, os.W_OK) or not _writable_folder(path.parent):
            shm = path.with_name(path.name + "-shm")
            access = "ro" if shm.exists() or _writable_folder(path.parent) else "immutable"
            return SqliteTarget(path, access)
        return SqliteTarget(path, "rw")
    if not create_folder and not path.parent.is_dir():
        raise InputError(
            "its folder does not exist: give the path of a new catalog in an existing folder", file=str(path)
        )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(
            f"cannot create the database's folder: {exc.strerror or exc}", file=str(path)
        ) from None
    if not _writable_folder(path.parent):
        raise InputError(
            "does not exist and its folder is read-only: cannot create the database", file=str(path)
        )
    return SqliteTarget(path, "rw")


def describe_url(url: URL) -> str:
    """The database for a message: the SQLite file, or the server URL without its password."""
    if url.get_backend_name() == "sqlite":
        return str(Path(url.database or "").expanduser())
    return url.render_as_string(hide_password=True)


def _message(text_: str) -> str | None:
    lower = text_.lower()
    if "database or disk is full" in lower or "no space left" in lower or "disk full" in lower:
        return "the disk is full: nothing was written; free some space and run the command again"
    if "disk i/o error" in lower:
        return (
            "the disk failed a read or write (disk I/O error: full, removed or failing, or a file-size limit?): "
            "nothing was written; check the disk and run the command again"
        )
    if "readonly database" in lower:
        return (
            "the database is read-only here: reads work, writes need write access to the file and its folder"
        )
    if "file is not a database" in lower or "database disk image is malformed" in lower:
        return (
            "is not a usable SQLite database (damaged?): restore your last backup; 'polstd db check' says "
            "what is damaged"
        )
    if "unable to open database file" in lower:
        return "cannot open the database file (its folder is missing or not accessible)"
    if "connection refused" in lower or "could not connect" in lower or "connection timeout" in lower:
        return "cannot reach the PostgreSQL server (is it running? check the host and port of --db)"
    if "could not translate host name" in lower or "name or service not known" in lower:
        return "cannot find the PostgreSQL server's host (check the host of --db)"
    if "password authentication failed" in lower or "role" in lower and "does not exist" in lower:
        return "the PostgreSQL server refused the login (check the user and password of --db)"
    if 'database "' in lower and "does not exist" in lower:
        return "the PostgreSQL database does not exist (create it, or check the name in --db)"
    return None


def database_failure(original: BaseException, url: URL) -> DatabaseStateError | None:
    """The user's error for a driver failure they can fix, or None (a bug: keep the traceback)."""
    message = _message(str(original))
    if message is None:
        return None
    return DatabaseStateError(f"{describe_url(url)}: {message}")
