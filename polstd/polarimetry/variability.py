"""Is a star's polarization variable?  A test of its (q, u) across epochs, and the object types that vary.

* **Across epochs.**  In each filter, the measurements of one epoch (one UTC date; without an epoch, one
  original reference) are one value; with two or more epochs, χ² of their q and u about the weighted mean
  (ν = 2(n − 1)) is compared with the errors.  A filter inconsistent at more than 3σ (p-value < 0.0027)
  makes the star ``variable``, and the excess scatter τ, with χ²/ν = 1 + τ²/⟨σ²⟩, is what its predictions'
  uncertainties grow by (in quadrature): a calibrator's value is only as good as its stability.
* **By object type.**  T Tauri stars, young stellar objects, emission-line (Be, Ae) and variable-star types
  (SIMBAD's or the catalog's object type) are flagged ``variable`` too: Glass C is a T Tauri star.

Percent for q, u and their errors.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass
from typing import NamedTuple

#: A star whose epochs disagree at more than this many σ (two-sided Gaussian equivalent) is variable.
VARIABILITY_SIGMA = 3.0
VARIABILITY_P_VALUE = 0.0027
#: SIMBAD object types (and common catalog spellings) of stars whose polarization may vary.
VARIABLE_OBJECT_TYPES = frozenset(
    t.casefold()
    for t in (
        "TTauri*",
        "TT*",
        "TTau*",
        "T Tauri",
        "YSO",
        "Y*O",
        "Y*?",
        "Ae*",
        "Ae*?",
        "Be*",
        "Be*?",
        "Em*",
        "V*",
        "V*?",
        "Variable*",
        "Pulsating*",
        "Pu*",
        "RotV*",
        "Ro*",
        "Eruptive*",
        "Er*",
        "Irregular_V*",
        "Ir*",
        "Orion_V*",
        "Or*",
        "Cepheid",
        "Ce*",
        "cC*",
        "deltaCep",
        "RRLyrae",
        "RR*",
        "Mira",
        "Mi*",
        "LongPeriodV*",
        "LP*",
        "EB*",
        "EclBin",
        "BYDra",
        "BY*",
        "RSCVn",
        "RS*",
        "Flare*",
        "Fl*",
        "gammaDor",
        "gD*",
        "delSct",
        "dS*",
        "bCep",
        "SX*",
        "Symbiotic*",
        "Sy*",
        "CataclyV*",
        "CV*",
        "Nova",
        "No*",
        "HerbigAe/Be*",
        "Herbig Ae/Be",
    )
)


def object_type_varies(object_type: str | None) -> bool:
    """True for a SIMBAD-style object type of stars whose polarization may vary (T Tauri, YSO, Be, V* ...)."""
    return object_type is not None and object_type.strip().casefold() in VARIABLE_OBJECT_TYPES


class EpochMeasurement(NamedTuple):
    """A measurement as the variability test sees it (percent; σ the same on q and u).  A named tuple: one
    is made per measurement of every star a catalog ingest refits."""

    filter_name: str
    q: float
    u: float
    sigma: float
    epoch: dt.datetime | None = None
    reference: str | None = None

    @property
    def epoch_key(self) -> str:
        if self.epoch is not None:
            return self.epoch.date().isoformat()
        return f"reference {self.reference}" if self.reference else "unknown epoch"


@dataclass(frozen=True)
class EpochTest:
    """The across-epoch test of one filter."""

    filter_name: str
    epochs: int
    chi2: float
    dof: int
    p_value: float
    excess_sigma_pct: float

    @property
    def variable(self) -> bool:
        return self.p_value < VARIABILITY_P_VALUE

    def to_dict(self) -> dict:
        return {
            "filter": self.filter_name,
            "epochs": self.epochs,
            "chi2": self.chi2,
            "dof": self.dof,
            "p_value": self.p_value,
            "excess_sigma_pct": self.excess_sigma_pct,
            "variable": self.variable,
        }


def _epoch_means(measurements: list[EpochMeasurement]) -> tuple[list[float], list[float], list[float]]:
    """Weighted mean q, u and their σ of each epoch.  Plain floats: a star has a handful of epochs, and
    numpy's per-call cost on such small arrays was most of a catalog refit's time."""
    sums: dict[str, list[float]] = {}
    for m in measurements:
        w = 1.0 / m.sigma**2
        acc = sums.setdefault(m.epoch_key, [0.0, 0.0, 0.0])
        acc[0] += w
        acc[1] += w * m.q
        acc[2] += w * m.u
    weights = [acc[0] for acc in sums.values()]
    return (
        [acc[1] / acc[0] for acc in sums.values()],
        [acc[2] / acc[0] for acc in sums.values()],
        [1.0 / math.sqrt(w) for w in weights],
    )


def _testable(m: EpochMeasurement) -> bool:
    """A measurement with a finite (q, u) and a positive finite σ."""
    return math.isfinite(m.sigma) and m.sigma > 0 and math.isfinite(m.q) and math.isfinite(m.u)


def epoch_tests(measurements: list[EpochMeasurement]) -> list[EpochTest]:
    """The across-epoch test of every filter measured at two or more epochs."""
    by_filter: dict[str, list[EpochMeasurement]] = {}
    for m in measurements:
        if _testable(m):
            by_filter.setdefault(m.filter_name, []).append(m)
    tests = []
    for name, members in sorted(by_filter.items()):
        if len(members) < 2:  # one epoch: nothing to compare (most catalog stars, every filter)
            continue
        q, u, s = _epoch_means(members)
        if len(q) < 2:
            continue
        w = [1.0 / si**2 for si in s]
        total = math.fsum(w)
        qm = math.fsum(wi * qi for wi, qi in zip(w, q, strict=True)) / total
        um = math.fsum(wi * ui for wi, ui in zip(w, u, strict=True)) / total
        chi2 = math.fsum(wi * ((qi - qm) ** 2 + (ui - um) ** 2) for wi, qi, ui in zip(w, q, u, strict=True))
        dof = 2 * (len(q) - 1)
        excess = math.sqrt(max(chi2 / dof - 1.0, 0.0) * math.fsum(si**2 for si in s) / len(s))
        # The χ² survival function (dof, χ²), imported only when a filter has epochs to compare: reading a
        # star, or fitting stars measured once per filter (a catalog), does not pay scipy.special's 0.2 s.
        from scipy.special import chdtrc as chi2_survival

        tests.append(EpochTest(name, len(q), chi2, dof, float(chi2_survival(dof, chi2)), excess))
    return tests
