"""Files written whole or not at all, and never over something that is not ours to replace.

Every export and backup is written to a temporary file in the destination's directory, flushed to disk,
then renamed over the destination: a full disk or a crash leaves the previous file intact and no partial
file.  An existing destination is refused unless ``overwrite``; a destination that is not a regular file
(a directory, a device, a symbolic link) is always refused — polstd never deletes what is there.
"""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from polstd.errors import InputError


def check_destination(path: str | Path, *, overwrite: bool) -> Path:
    """The destination as a Path, or InputError (exists without ``overwrite``, or not a regular file)."""
    path = Path(path).expanduser()
    if path.is_symlink() or (path.exists() and not path.is_file()):
        raise InputError("is not a regular file; refusing to replace it", file=str(path))
    if path.exists() and not overwrite:
        raise InputError("already exists; give --overwrite to replace it", file=str(path))
    if not path.parent.is_dir():
        raise InputError("its folder does not exist", file=str(path))
    return path


@contextlib.contextmanager
def atomic_path(path: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed over ``path`` when the block succeeds."""
    target = check_destination(path, overwrite=overwrite)
    _remove_abandoned(target)
    try:
        handle, temporary = tempfile.mkstemp(
            prefix=f".{target.name}.{os.getpid()}.", suffix=".partial", dir=target.parent
        )
    except OSError as exc:  # a read-only folder or file system, /proc, a full disk
        raise InputError(f"cannot write: {_reason(exc)}", file=str(target)) from None
    os.close(handle)
    temporary_path = Path(temporary)
    try:
        yield temporary_path
        with open(temporary_path, "rb+") as written:
            os.fsync(written.fileno())
        os.replace(temporary_path, target)
    except OSError as exc:
        raise InputError(f"cannot write: {_reason(exc)}", file=str(target)) from None
    finally:
        temporary_path.unlink(missing_ok=True)


def _reason(exc: OSError) -> str:
    """An OSError in words: the disk's state named as the user would look for it."""
    if exc.errno == errno.ENOSPC:
        return "the disk is full"
    if exc.errno == errno.EFBIG:
        return "the file is over this process's size limit (ulimit -f)"
    return str(exc.strerror or exc)


def _remove_abandoned(target: Path) -> None:
    """Remove the temporary files of earlier writes of ``target`` whose process is gone (killed mid-write):
    their name carries the writer's pid, and only a dead writer's file is removed."""
    for leftover in target.parent.glob(f".{glob.escape(target.name)}.*.partial"):
        pid_text = leftover.name[len(target.name) + 2 :].split(".", 1)[0]
        if pid_text.isdigit() and not _alive(int(pid_text)):
            leftover.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def write_text(path: str | Path, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8) atomically; returns the path written."""
    with atomic_path(path, overwrite=overwrite) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return Path(path).expanduser()


def write_with(path: str | Path, writer: Callable[[Path], None], *, overwrite: bool = False) -> Path:
    """Let ``writer`` write to a temporary path, then rename it over ``path``."""
    with atomic_path(path, overwrite=overwrite) as temporary:
        writer(temporary)
    return Path(path).expanduser()
