"""Star identifiers as astronomers type them: one normalizer for every command and every file.

:func:`normalize_identifier` maps the spellings SIMBAD treats as one name to
one key: case and whitespace do not matter (``hd 204827``, ``HD204827``),
leading zeros do not matter (``HD 098143``, ``TYC 3963-00164-1``,
``CD-75 00527``), ``HDE`` is ``HD``, and SIMBAD's object-kind prefixes
(``V*``, ``*``, ``**``, ``NAME``) are dropped.  :func:`display_identifier`
writes a name the way SIMBAD does (``HD 204827``, ``BD+58 2272``,
``TYC 3963-164-1``).  Names that follow no catalogue pattern are only
case-folded and whitespace-collapsed.

The Durchmusterung numbers of Heiles (2000) arrive as zone.number floats: BD
with four digits after the point (``58.2272`` is BD+58 2272, ``57.026`` is
BD+57 260), CD and CPD with five (``-85.00183`` is CPD−85 183); a float
export drops trailing zeros, which are restored.  Values with more digits
than the survey allows are not guessed: :func:`survey_identifier` returns
them as a problem to report.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

from polstd.errors import InputError

_WHITESPACE = re.compile(r"\s+")
#: SIMBAD's object-kind prefixes, which are not part of the name ("V* RY Tau" is "RY Tau").
_KIND_PREFIX = re.compile(r"^(?:v\*|\*\*|\*|name|em\*|v\?\*)\s+")
#: Catalogues numbered by one integer (with an optional component letter), and their aliases.
_NUMBERED = re.compile(r"^(hde|hd|hip|hr|sao|gj|gl)\s*0*(\d+)\s*([a-z]?)$")
_ALIASES = {"hde": "hd"}
_TYCHO = re.compile(r"^tyc\s*0*(\d+)\s*-\s*0*(\d+)\s*-\s*(\d)$")
_DURCHMUSTERUNG = re.compile(r"^(bd|cd|cpd)\s*([+-])\s*0*(\d+)\s*[°\s]\s*0*(\d+)\s*([a-z]?)$")
_GAIA = re.compile(r"^gaia\s*(dr\d|edr\d)\s*(\d+)$")
_DISPLAY = {
    "hd": "HD",
    "hip": "HIP",
    "hr": "HR",
    "sao": "SAO",
    "gj": "GJ",
    "gl": "Gl",
    "bd": "BD",
    "cd": "CD",
    "cpd": "CPD",
    "tyc": "TYC",
}
#: Digits after the point of the Durchmusterung numbers in Heiles' zone.number floats.
SURVEY_DIGITS = {"BD": 4, "CD": 5, "CPD": 5}


def normalize_text(text: str) -> str:
    """Case-folded text with runs of whitespace collapsed to one space (references, free names)."""
    return _WHITESPACE.sub(" ", str(text)).strip().casefold()


def _parts(name: str) -> tuple[str, str] | None:
    """(catalogue, number) of a recognized identifier, in normalized spelling; None otherwise."""
    text = _KIND_PREFIX.sub("", normalize_text(name))
    if match := _NUMBERED.match(text):
        return _ALIASES.get(match.group(1), match.group(1)), f"{int(match.group(2))}{match.group(3)}"
    if match := _TYCHO.match(text):
        return "tyc", f"{int(match.group(1))}-{int(match.group(2))}-{match.group(3)}"
    if match := _DURCHMUSTERUNG.match(text):
        catalogue, sign, zone, number, component = match.groups()
        return catalogue, f"{sign}{int(zone):02d} {int(number)}{component}"
    if match := _GAIA.match(text):
        return f"gaia {match.group(1)}", match.group(2)
    return None


def normalize_identifier(name: str) -> str:
    """The key of a name: ``"HD204827"``, ``"hd 204827"`` and ``"V* HD 204827"`` all give ``"hd 204827"``."""
    parts = _parts(name)
    if parts is None:
        return _KIND_PREFIX.sub("", normalize_text(name))
    catalogue, number = parts
    return f"{catalogue}{number}" if catalogue in ("bd", "cd", "cpd") else f"{catalogue} {number}"


def display_identifier(name: str) -> str:
    """A name as SIMBAD writes it (``HD 204827``, ``BD+58 2272``, ``TYC 3963-164-1``); others whitespace-collapsed."""
    parts = _parts(name)
    if parts is None:
        return _WHITESPACE.sub(" ", str(name)).strip()
    catalogue, number = parts
    if catalogue.startswith("gaia"):
        return f"Gaia {catalogue.split()[1].upper()} {number}"
    label = _DISPLAY.get(catalogue, catalogue.upper())
    return f"{label}{number.upper()}" if catalogue in ("bd", "cd", "cpd") else f"{label} {number.upper()}"


@dataclass(frozen=True)
class SuspectIdentifier:
    """A catalogue number that cannot be read without guessing (reported, and the row flagged)."""

    column: str
    value: str
    reason: str


def survey_identifier(prefix: str, text: str | None) -> tuple[str | None, SuspectIdentifier | None]:
    """``("HD 79837", None)``; Heiles' BD/CD/CPD zone.number floats become ``BD+58 2272`` / ``CPD-85 183``.

    A float export drops trailing zeros (``-59.0686`` is CPD−59 6860, ``57.026`` is BD+57 260), so the
    digits after the point are right-padded to the survey's width (BD 4, CD and CPD 5).  More digits than
    that cannot be read without guessing: the identifier is None and the problem is returned.
    """
    if text is None:
        return None, None
    if prefix in SURVEY_DIGITS:
        match = re.fullmatch(r"([+-]?)(\d+)\.(\d+)", text)
        if not match:
            return f"{prefix}{text}", None
        sign, zone, digits = match.group(1) or "+", match.group(2), match.group(3)
        width = SURVEY_DIGITS[prefix]
        if len(digits) > width:
            return None, SuspectIdentifier(
                prefix, text, f"{len(digits)} digits after the point, {prefix} numbers have {width}: not read"
            )
        return f"{prefix}{sign}{int(zone):02d} {int(digits.ljust(width, '0'))}", None
    try:
        return f"{prefix} {int(float(text))}", None
    except (ValueError, OverflowError):  # not a number, or inf/nan: kept as written
        return f"{prefix} {text}", None


_PREFIX = re.compile(r"^([a-z]+(?: dr\d)?)[ +-]?")


def identifier_prefix(normalized: str) -> str | None:
    """The catalogue part of a normalized identifier (``hd``, ``cpd``, ``gaia dr3`` ...)."""
    match = _PREFIX.match(normalized)
    return match.group(1) if match else None


def contradicts(names_a: AbstractSet[str], names_b: AbstractSet[str]) -> bool:
    """True when two sets of normalized names share none but number the same catalogue differently.

    HD 1 and HD 2 are two stars however close they are; HD 1 and HIP 5 may be one.
    """
    if names_a & names_b:
        return False
    prefixes_a: dict[str, set[str]] = {}
    for name in names_a:
        prefix = identifier_prefix(name)
        if prefix:
            prefixes_a.setdefault(prefix, set()).add(name)
    return any(
        (prefix := identifier_prefix(n)) in prefixes_a and n not in prefixes_a[prefix] for n in names_b
    )


def closest_identifiers(name: str, known: list[str], n: int = 3) -> list[str]:
    """The known names (as written) most like ``name``, for a "did you mean" (same catalogue first)."""
    key = normalize_identifier(name)
    by_key: dict[str, str] = {}
    for written in known:
        by_key.setdefault(normalize_identifier(written), written)
    prefix = identifier_prefix(key)
    pool = [k for k in by_key if identifier_prefix(k) == prefix] if prefix else []
    matches = difflib.get_close_matches(key, pool, n=n, cutoff=0.6) if pool else []
    if len(matches) < n:
        matches += [
            m for m in difflib.get_close_matches(key, list(by_key), n=n, cutoff=0.6) if m not in matches
        ]
    return [by_key[m] for m in matches[:n]]


#: Gaia DR3 source ids are positive 64-bit integers (HEALPix index × 2**35 + a running number).
GAIA_SOURCE_ID_MAX = 2**63 - 1
_GAIA_PREFIX = re.compile(r"^\s*(?:gaia\s*)?(?:dr3\s*)?", re.IGNORECASE)


def parse_gaia_source_id(
    text: str | None, *, file: str, line: int | None, field: str = "gaia_source_id"
) -> int | None:
    """A Gaia DR3 source id (a positive 64-bit integer, optionally written ``Gaia DR3 N``), or None."""
    if text is None:
        return None
    digits = _GAIA_PREFIX.sub("", str(text)).strip()
    if not digits:
        return None
    try:
        value = int(digits)
    except ValueError:
        raise InputError(f"not an integer: {text!r}", file=file, line=line, field=field) from None
    if not 0 < value <= GAIA_SOURCE_ID_MAX:
        raise InputError(
            f"not a Gaia source id (a positive 64-bit integer): {text!r}", file=file, line=line, field=field
        )
    return value
