"""Opening the text files users give polstd: UTF-8 (a byte-order mark is dropped), UTF-16 when its
byte-order mark declares it; anything else is refused with the line of the first bad byte and the remedy.

Every reader of a user's text file (measurement and catalog tables, Whittet's files, selection and mapping
TOML, Mueller JSON) opens it here, so the rule is the same for all of them.
"""

from __future__ import annotations

import codecs
import io
import os
import stat
from pathlib import Path
from typing import TextIO

from polstd.errors import InputError

#: Byte-order marks and the encodings they declare.
_BOMS = (
    (codecs.BOM_UTF8, "utf-8-sig"),
    (codecs.BOM_UTF16_LE, "utf-16"),
    (codecs.BOM_UTF16_BE, "utf-16"),
)


def _declared_encoding(head: bytes) -> str:
    for bom, encoding in _BOMS:
        if head.startswith(bom):
            return encoding
    return "utf-8"


#: Bytes looked at for binary content before a file is read, and the run of NUL bytes that no text has
#: (UTF-16 text has single NULs between ASCII characters, never eight NUL characters in a row).
BINARY_PEEK_BYTES, NUL_RUN = 1 << 16, b"\x00" * 16


def check_input_file(path: str | Path, *, text: bool = True) -> None:
    """Refuse, before anything is read, what cannot be a user's table: a missing file, a folder, a pipe or
    a device (polstd reads an input twice, to hash it and to parse it; a FIFO with no writer would wait for
    ever), and, for a ``text`` file, a binary one (a run of NUL bytes in its first 64 KiB).

    Parameters
    ----------
    path
        The file given.
    text
        Whether the file must be text (a FITS table is not).

    Raises
    ------
    InputError
        Naming the file and what it is.
    """
    name = str(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise InputError("no such file", file=name) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=name) from None
    if stat.S_ISDIR(mode):
        raise InputError("is a folder, not a file", file=name)
    if not stat.S_ISREG(mode):
        raise InputError(
            "is a pipe or a device, not a regular file: polstd reads an input twice (to hash it and to "
            "parse it); save it to a file first",
            file=name,
        )
    if not text:
        return
    try:
        with open(path, "rb") as handle:
            head = handle.read(BINARY_PEEK_BYTES)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", file=name) from None
    if (at := head.find(NUL_RUN)) >= 0:
        raise InputError(f"is a binary file (NUL bytes from byte {at}), not a text table", file=name)


def open_text(path: str | Path) -> TextIO:
    """The file as a text stream (``newline=""``: the CSV reader sees quoted line breaks as they are).

    Raises
    ------
    InputError
        The file cannot be opened (naming it and the reason).
    """
    name = str(path)
    check_input_file(path)  # a missing file, a folder, a pipe, a binary file: one line each, before opening
    try:
        raw = open(path, "rb")  # noqa: SIM115 (returned to the caller, who closes it)
    except OSError as exc:  # gone or unreadable since the check
        raise InputError(f"cannot read: {exc.strerror or exc}", file=name) from None
    encoding = _declared_encoding(raw.peek(4)[:4] if hasattr(raw, "peek") else b"")
    return io.TextIOWrapper(raw, encoding=encoding, errors="strict", newline="")


def decoding_error(path: str | Path, exc: UnicodeDecodeError) -> InputError:
    """The message for a file that is not UTF-8: the line of the first bad byte, a guess, the remedy."""
    name = str(path)
    line, bad = _first_bad_line(path)
    if bad is not None and b"\x00" in bad:
        guess = "it looks like UTF-16 without a byte-order mark"
        source = "utf-16"
    else:
        guess = "it looks like Latin-1 (ISO 8859-1) or Windows-1252"
        source = "latin1"
    return InputError(
        f"not UTF-8 ({exc.reason} at byte 0x{exc.object[exc.start]:02x}); {guess}: convert it, e.g. "
        f"'iconv -f {source} -t utf-8 {Path(name).name} > {Path(name).stem}.utf8{Path(name).suffix}'",
        file=name,
        line=line,
    )


def _first_bad_line(path: str | Path) -> tuple[int | None, bytes | None]:
    try:
        with open(path, "rb") as handle:
            head = handle.read(4)
            handle.seek(len(codecs.BOM_UTF8) if head.startswith(codecs.BOM_UTF8) else 0)
            for number, line in enumerate(handle, start=1):
                try:
                    line.decode("utf-8")
                except UnicodeDecodeError:
                    return number, line
    except OSError:
        pass
    return None, None


def read_text(path: str | Path) -> str:
    """The whole file as text (for the small files: TOML, JSON, Whittet's tables), decoded as above."""
    with open_text(path) as handle:
        try:
            return handle.read()
        except UnicodeDecodeError as exc:
            raise decoding_error(path, exc) from None


def read_toml(path: str | Path, what: str) -> dict:
    """A TOML document (``what`` names it in messages: "the criteria", "the column mapping")."""
    import tomllib

    text_ = read_text(path)
    try:
        return tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)
        reason = getattr(exc, "msg", str(exc))
        raise InputError(f"{what} is not valid TOML: {reason}", file=str(path), line=line) from None
