"""A calibrator set resolved for one band: each member's adopted values and where they come from (pure).

Which values a set uses is its *value mode*:

* ``published`` — each member's published prediction (the built-in sets' default: the paper's values, which
  no new night can change behind the user's back);
* ``current`` — each member's current fit, else its published prediction (user sets' default);
* ``fit:ID`` — the catalog as it was when fit ``ID`` was made: each member's newest fit (or published
  prediction) with an id ≤ ID;
* ``fit:ID1,ID2,ID3`` — these fits, one per member (weak first).

Every member's value carries its provenance: the published source, or the fit with the measurements,
sources and HONIR constants versions behind it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from polstd.budget.inputs import Calibrator
from polstd.errors import InputError
from polstd.polarimetry.stokes import angle_difference_deg

VALUE_MODES = ("published", "current")
#: A member whose value moved by more than this many of its (earlier) σ makes a saved budget stale.
STALE_SIGMA = 1.0


@dataclass(frozen=True)
class ValueMode:
    """``published``, ``current``, ``fit:ID`` (a snapshot) or ``fit:ID1,ID2,ID3`` (one fit per member)."""

    kind: str
    fit_ids: tuple[int, ...] = ()

    def __str__(self) -> str:
        return self.kind if self.kind in VALUE_MODES else "fit:" + ",".join(str(i) for i in self.fit_ids)

    @property
    def snapshot_id(self) -> int | None:
        return self.fit_ids[0] if self.kind == "fit" and len(self.fit_ids) == 1 else None

    @property
    def member_fit_ids(self) -> tuple[int, ...] | None:
        return self.fit_ids if self.kind == "fit" and len(self.fit_ids) == 3 else None


def parse_value_mode(text: str | ValueMode | None, default: str) -> ValueMode:
    """A value mode from ``published``, ``current``, ``fit:ID`` or ``fit:ID1,ID2,ID3`` (None: ``default``)."""
    if isinstance(text, ValueMode):
        return text
    value = (text or default).strip().lower()
    if value in VALUE_MODES:
        return ValueMode(value)
    if value.startswith("fit:"):
        try:
            ids = tuple(int(x) for x in value[4:].split(","))
        except ValueError:
            ids = ()
        if len(ids) in (1, 3) and all(i > 0 for i in ids):
            return ValueMode("fit", ids)
    raise InputError(f"expected published, current, fit:ID or fit:ID1,ID2,ID3, got {text!r}", field="values")


@dataclass(frozen=True)
class ValueOrigin:
    """Where a member's value comes from."""

    kind: str  # "published" | "fit" | "reference"
    fit_id: int | None = None
    source: str | None = None  # the published source
    status: str | None = None
    flags: tuple[str, ...] = ()
    measurements: tuple[int, ...] = ()
    sources: tuple[str, ...] = ()
    constants_versions: tuple[str, ...] = ()
    code_version: str | None = None

    @property
    def uncalibrated(self) -> bool:
        """Built on HONIR measurements reduced without instrument constants (the identity)."""
        return "identity" in self.constants_versions

    def describe(self) -> str:
        if self.kind == "reference":
            return "fixed reference value"
        if self.kind == "published":
            return f"published ({self.source})" if self.source else f"published prediction #{self.fit_id}"
        detail = f"{len(self.measurements)} measurement(s)"
        if self.sources:
            detail += " from " + ", ".join(self.sources)
        if self.constants_versions:
            detail += "; HONIR constants " + ", ".join(self.constants_versions)
        flags = f"; {', '.join(self.flags)}" if self.flags else ""
        return f"serkowski fit #{self.fit_id} ({self.status}; {detail}{flags})"

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "fit_id": self.fit_id,
            "source": self.source,
            "status": self.status,
            "flags": list(self.flags),
            "measurements": list(self.measurements),
            "sources": list(self.sources),
            "constants_versions": list(self.constants_versions),
            "code_version": self.code_version,
        }


def cited_origin(member: dict[str, Any]) -> str:
    """Where a member's values come from, naming the fit or published prediction by id: a
    :meth:`MemberValue.to_dict` object as the suggestion lines print it (``published (…) #12``,
    ``serkowski fit #7 (…)``)."""
    origin, fit_id = member["origin"], member["provenance"]["fit_id"]
    return origin if "#" in origin or fit_id is None else f"{origin} #{fit_id}"


@dataclass(frozen=True)
class MemberValue:
    """A member's calibrator values in one band (percent, degrees) and where they come from."""

    calibrator: Calibrator
    origin: str
    provenance: ValueOrigin = field(default_factory=lambda: ValueOrigin("reference"))

    def to_dict(self) -> dict[str, Any]:
        c = self.calibrator
        return {
            "star": c.name,
            "role": c.role,
            "p_pct": c.p_pct,
            "p_err_pct": c.p_err_pct,
            "pa_deg": c.pa_deg,
            "pa_err_deg": c.pa_err_deg,
            "origin": self.origin,
            "provenance": self.provenance.to_dict(),
        }


@dataclass(frozen=True)
class SetValues:
    """A calibrator set resolved for one band, in one value mode."""

    name: str
    scenario: str
    band: str
    description: str | None
    calibrator_noise_pct: float | None
    dither: bool
    members: tuple[MemberValue, ...]
    mode: ValueMode = field(default_factory=lambda: ValueMode("current"))

    @property
    def calibrators(self) -> tuple[Calibrator, Calibrator, Calibrator]:
        return tuple(m.calibrator for m in self.members)  # type: ignore[return-value]

    @property
    def fit_ids(self) -> list[int]:
        return [m.provenance.fit_id for m in self.members if m.provenance.fit_id is not None]


@dataclass(frozen=True)
class MemberChange:
    """How far a member's value moved from a saved budget's, in that budget's σ."""

    star: str
    fit_then: int | None
    fit_now: int | None
    p_sigma: float
    pa_sigma: float

    @property
    def stale(self) -> bool:
        return max(self.p_sigma, self.pa_sigma) > STALE_SIGMA

    def describe(self) -> str:
        return (
            f"{self.star}: {_fit_label(self.fit_then)} → {_fit_label(self.fit_now)}, p moved "
            f"{self.p_sigma:.1f}σ and PA {self.pa_sigma:.1f}σ"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "star": self.star,
            "fit_then": self.fit_then,
            "fit_now": self.fit_now,
            "p_sigma": self.p_sigma,
            "pa_sigma": self.pa_sigma,
            "stale": self.stale,
        }


def _fit_label(fit_id: int | None) -> str:
    return "—" if fit_id is None else f"#{fit_id}"


def member_changes(saved: list[dict[str, Any]], now: tuple[MemberValue, ...]) -> list[MemberChange]:
    """Each member's move from a saved run's calibrators (``config["calibrators"]``) to the values now."""
    out = []
    for then, value in zip(saved, now, strict=True):
        c = value.calibrator
        p_sigma = (
            abs(c.p_pct - then["p_pct"]) / then["p_err_pct"]
            if then["p_err_pct"]
            else (0.0 if c.p_pct == then["p_pct"] else float("inf"))
        )
        dpa = abs(float(angle_difference_deg(c.pa_deg, then["pa_deg"])))
        pa_sigma = dpa / then["pa_err_deg"] if then["pa_err_deg"] else (0.0 if dpa == 0 else float("inf"))
        fit_then = (then.get("provenance") or {}).get("fit_id")
        out.append(
            MemberChange(
                c.name,
                fit_then,
                value.provenance.fit_id,
                float(p_sigma),
                float(np.nan_to_num(pa_sigma, nan=0.0)),
            )
        )
    return out
