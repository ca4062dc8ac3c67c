"""HONIR calibration constants: validating a version's rows and reading a constants table (pure)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from polstd.errors import InputError
from polstd.honir.night_files import REDUCED_CONSTANTS
from polstd.honir.reduction import HONIR_BANDS
from polstd.io.text_tables import parse_float, read_table

CONSTANT_COLUMNS = ["version", "band", "efficiency", "q_inst", "u_inst", "pa_zero_deg"]
#: Version names that mean something else: no constants, and values already calibrated.
RESERVED_VERSIONS = ("identity", REDUCED_CONSTANTS)
#: A plausible polarization efficiency (fraction): below 5 % an instrument does not measure polarization
#: (and dividing by 1e-300 gives numbers no polarimeter measures).
EFFICIENCY_RANGE = (0.05, 1.5)


@dataclass(frozen=True)
class ConstantsRow:
    """One band of a constants version, validated (efficiency a fraction; q, u percent; θ0 degrees)."""

    version: str
    band: str
    efficiency: float
    q_inst: float
    u_inst: float
    pa_zero_deg: float
    note: str | None = None


def validate_constants(
    version: str | None,
    band: str | None,
    *,
    efficiency: float,
    q_inst: float,
    u_inst: float,
    pa_zero_deg: float,
    note: str | None = None,
    file: str | None = None,
    line: int | None = None,
) -> ConstantsRow:
    """A :class:`ConstantsRow`, or InputError naming the field (and ``file:line`` for a table)."""
    where: dict[str, Any] = {"file": file, "line": line}
    version = (version or "").strip()
    if not version or version in RESERVED_VERSIONS:
        raise InputError(
            f"a constants version needs a name other than {' or '.join(RESERVED_VERSIONS)}, got {version!r}",
            field="version",
            **where,
        )
    band = (band or "").strip().upper()
    if band not in HONIR_BANDS:
        raise InputError(
            f"unknown band {band!r}: HONIR bands are {', '.join(HONIR_BANDS)}", field="band", **where
        )
    low, high = EFFICIENCY_RANGE
    if not (low < efficiency <= high):
        raise InputError(
            f"the polarization efficiency must be in ({low:g}, {high:g}], got {efficiency}",
            field="efficiency",
            **where,
        )
    return ConstantsRow(version, band, efficiency, q_inst, u_inst, pa_zero_deg, note)


def read_constants_table(path: str | Path) -> list[tuple[int, ConstantsRow]]:
    """(line, row) of a constants table (``version, band, efficiency, q_inst, u_inst, pa_zero_deg`` [``note``])."""
    table = read_table(path)
    missing = [c for c in CONSTANT_COLUMNS if c not in table.columns]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)}", file=table.path, line=1)
    rows = []
    for row in table.rows:
        values: dict[str, Any] = {
            c: parse_float(row, c, table.path, required=True)
            for c in ("efficiency", "q_inst", "u_inst", "pa_zero_deg")
        }
        rows.append(
            (
                row.line,
                validate_constants(
                    row.get("version"),
                    row.get("band"),
                    note=row.get("note"),
                    file=table.path,
                    line=row.line,
                    **values,
                ),
            )
        )
    return rows
