"""What a Serkowski fit is given (pure, light: no SciPy): the settings, a star's inputs and its
measurements.  :mod:`polstd.polarimetry.star_fits` fits them; the database layer builds them.
Percent, degrees, nm."""

from __future__ import annotations

import datetime as dt
import operator
from dataclasses import dataclass
from typing import NamedTuple

from polstd.cached_attribute import cached_attribute
from polstd.polarimetry.stokes import qu_of

#: Statuses of fits that have a model (and so predictions): λmax fitted, from the prior, or fixed (stored by
#: polstd 0.1).
MODEL_STATUSES = ("ok", "lambda_max_prior", "lambda_max_fixed")
#: The measurements fits use: single values and the combination of a night's sets (not the sets themselves).
FIT_KINDS = ("single", "combined")


@dataclass(frozen=True)
class FitSettings:
    """How to fit: the K prescription and where the Kurucz grid is (None: $POLSTD_SPECTRA, $PYSYN_CDBS)."""

    k_mode: str = "1.15"
    spectra_dir: str | None = None


class FitMeasurement(NamedTuple):
    """The part of a measurement a fit uses (percent, degrees, nm) and where it comes from.  A named tuple:
    one is made per measurement of every star an ingest refits (a frozen dataclass's constructor, which sets
    each of its 14 fields through ``object.__setattr__``, cost a tenth of reading a streamed file's
    measurements back for their fits)."""

    filter_name: str
    wavelength_nm: float | None
    q: float | None
    u: float | None
    q_err: float | None
    u_err: float | None
    p: float | None
    p_err: float | None
    pa: float | None
    id: int | None = None
    epoch: dt.datetime | None = None
    reference: str | None = None
    source: str | None = None
    constants_version: str | None = None

    @classmethod
    def from_row(cls, row: dict, source: str | None) -> FitMeasurement:
        """A measurement about to be stored (its column values; ``source`` the name of its source)."""
        return cls(
            row["filter_name"],
            row.get("wavelength_nm"),
            row.get("q"),
            row.get("u"),
            row.get("q_err"),
            row.get("u_err"),
            row.get("p"),
            row.get("p_err"),
            row.get("pa"),
            None,
            row.get("epoch"),
            row.get("original_reference"),
            source,
            row.get("constants_version"),
        )

    @classmethod
    def from_columns(cls, columns: dict[str, list], source: str | None) -> list[FitMeasurement]:
        """Measurements about to be stored, given column by column (column → values, as
        :meth:`from_row` reads one row's)."""
        count = len(columns["filter_name"])
        missing = [None] * count
        return list(
            map(
                cls,
                *(columns.get(name, missing) for name in _STORED_COLUMNS),
                missing,
                columns.get("epoch", missing),
                columns.get("original_reference", missing),
                [source] * count,
                columns.get("constants_version", missing),
            )
        )

    def stokes(self) -> tuple[float, float, float]:
        """(q, u, σ) in percent; σq = σu = σp (the mean of σq and σu when both are given)."""
        if self.q is not None and self.u is not None:
            errors = [e for e in (self.q_err, self.u_err) if e is not None] or (
                [self.p_err] if self.p_err is not None else []
            )
            # sum / len is np.mean for one or two values, bit for bit, without numpy's per-call cost
            return self.q, self.u, float(sum(errors) / len(errors)) if errors else float("nan")
        q, u = qu_of(_number(self.p), _number(self.pa))
        return q, u, self.p_err if self.p_err is not None else float("nan")


#: The stored columns of FitMeasurement's fields before ``id``, in order.
_STORED_COLUMNS = ("filter_name", "wavelength_nm", "q", "u", "q_err", "u_err", "p", "p_err", "pa")


def _number(value: float | None) -> float:
    """A value as a float, NaN when missing (as numpy reads None)."""
    return float("nan") if value is None else float(value)


@dataclass(frozen=True)
class FitInput:
    """A star as a refit sees it: what sets its spectrum, and its measurements."""

    star_id: int
    name: str
    bp_rp: float | None
    spectral_type: str | None
    measurements: tuple[FitMeasurement, ...] = ()
    object_type: str | None = None

    @cached_attribute
    def usable(self) -> tuple[tuple[FitMeasurement, tuple[float, float, float]], ...]:
        """The measurements a fit can weight (a positive uncertainty) with their (q, u, σ); computed once per
        star (a fit, its variability tests and its provenance all ask)."""
        pairs = [(m, m.stokes()) for m in self.measurements]
        return tuple((m, v) for m, v in pairs if (v[2] or 0) > 0)

    def content_key(self) -> tuple:
        """Everything a fit is computed from, without the ids that the database gives (a fit computed from
        equal keys is the same fit: :class:`polstd.polarimetry.star_fits.PrecomputedFits`)."""
        return self._content_key

    @cached_attribute
    def _content_key(self) -> tuple:
        return (
            self.bp_rp,
            self.spectral_type,
            self.object_type,
            tuple(map(_MEASUREMENT_CONTENT, self.measurements)),
        )


#: A measurement's fields other than the id the database gives (in C: a key is built per measurement of
#: every star an ingest refits).
_MEASUREMENT_CONTENT = operator.attrgetter(*(name for name in FitMeasurement._fields if name != "id"))
