"""Stellar spectra for band averages: Teff from colour or spectral type, Kurucz models or a blackbody.

* ``teff_from_bp_rp``: a main-sequence relation, log10 Teff as a degree-7
  polynomial in Gaia BP−RP, fitted to E. Mamajek's dwarf colour–Teff table
  (version 2024.05.15) from B9V to M4.5V (−0.12 ≤ BP−RP ≤ 3.35; largest
  residual 1.8 %, rms 0.7 %).  Only the coefficients are kept here.  The
  paper used MIST; for reddened stars the observed colour makes Teff too low.
* ``teff_from_spectral_type``: the same table's sequence, kept as 33 anchors
  interpolated in log Teff on a numeric spectral-type scale (all 87 subtypes
  within 1.5 %).
* ``KuruczGrid``: ATLAS9 models at log g = 4.5, [M/H] = 0 from a directory of
  Kurucz ASCII spectra (``fp00t{Teff}g45k2*.txt``: Å, Eddington flux) or from
  the STScI ``$PYSYN_CDBS/grid/ck04models`` layout (``ckp00/ckp00_{Teff}.fits``,
  column ``g45``), interpolated linearly in Teff between the two
  neighbouring models.
* ``blackbody``: Planck F_λ at Teff, when no grid is available.

Wavelengths in nm; fluxes in arbitrary F_λ units (only shapes matter here).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from polstd.errors import InputError

#: log10(Teff) = Σ c_i (BP−RP)^i, fitted to Mamajek's table (see module docstring).
BP_RP_TEFF_COEFFICIENTS = (
    3.97332668,
    -0.405519406,
    0.461118462,
    -0.616349779,
    0.456475268,
    -0.177973146,
    0.0350208289,
    -0.00275256759,
)
BP_RP_RANGE = (-0.12, 3.35)

#: (numeric spectral type, Teff K): the anchors of Mamajek's dwarf sequence (O3V-M9.5V) that reproduce all
#: 87 of its subtypes within 1.5 % by log-linear interpolation; O = 0, B = 10, A = 20, F = 30, G = 40,
#: K = 50, M = 60.
SPECTRAL_TYPE_TEFF = (
    (3.0, 45900.0),
    (4.0, 42900.0),
    (6.0, 39800.0),
    (6.5, 38000.0),
    (7.0, 37900.0),
    (7.5, 36100.0),
    (10.0, 31400.0),
    (11.0, 26000.0),
    (11.5, 24500.0),
    (12.0, 20600.0),
    (13.0, 17000.0),
    (15.0, 15700.0),
    (16.0, 14500.0),
    (17.0, 14000.0),
    (19.0, 10700.0),
    (19.5, 10400.0),
    (20.0, 9700.0),
    (22.0, 8840.0),
    (24.0, 8250.0),
    (32.0, 6820.0),
    (40.0, 5930.0),
    (47.0, 5550.0),
    (52.0, 5100.0),
    (54.0, 4600.0),
    (57.0, 4090.0),
    (60.0, 3850.0),
    (63.0, 3430.0),
    (63.5, 3270.0),
    (65.0, 3060.0),
    (66.0, 2810.0),
    (68.0, 2570.0),
    (68.5, 2420.0),
    (69.5, 2330.0),
)
_CLASS_OFFSET = {"O": 0, "B": 10, "A": 20, "F": 30, "G": 40, "K": 50, "M": 60}
_SPECTRAL_TYPE = re.compile(r"^\s*([OBAFGKM])\s*(\d+(?:\.\d+)?)?")

DEFAULT_TEFF = 5800.0


def teff_from_bp_rp(bp_rp) -> np.ndarray:
    """Main-sequence Teff (K) from Gaia BP−RP; colours outside the fitted range are clipped to it."""
    colour = np.clip(np.asarray(bp_rp, dtype=float), *BP_RP_RANGE)
    return 10.0 ** np.polynomial.polynomial.polyval(colour, BP_RP_TEFF_COEFFICIENTS)


def spectral_type_code(spectral_type: str) -> float | None:
    """Numeric spectral type (B2 → 12, K0.5 → 50.5), or None when it cannot be read."""
    match = _SPECTRAL_TYPE.match(str(spectral_type or "").upper())
    if not match:
        return None
    subtype = float(match.group(2)) if match.group(2) else 0.0
    return _CLASS_OFFSET[match.group(1)] + subtype


def teff_from_spectral_type(spectral_type: str) -> float | None:
    """Dwarf Teff (K) for a spectral type such as ``"K0III"`` (luminosity class ignored), or None."""
    code = spectral_type_code(spectral_type)
    if code is None:
        return None
    codes, teffs = np.array(SPECTRAL_TYPE_TEFF).T
    return float(10.0 ** np.interp(code, codes, np.log10(teffs)))


@dataclass(frozen=True)
class TeffEstimate:
    """An effective temperature and how it was obtained."""

    teff_k: float
    method: str


def estimate_teff(bp_rp: float | None, spectral_type: str | None) -> TeffEstimate:
    """Teff from BP−RP when known, else from the spectral type, else 5800 K."""
    if bp_rp is not None and np.isfinite(bp_rp):
        clipped = not (BP_RP_RANGE[0] <= bp_rp <= BP_RP_RANGE[1])
        return TeffEstimate(
            float(teff_from_bp_rp(bp_rp)),
            f"BP-RP {bp_rp:.2f}" + (" (outside the relation: clipped)" if clipped else ""),
        )
    if spectral_type:
        teff = teff_from_spectral_type(spectral_type)
        if teff is not None:
            return TeffEstimate(teff, f"spectral type {spectral_type.strip()}")
    return TeffEstimate(DEFAULT_TEFF, "default 5800 K (no BP-RP or spectral type)")


def blackbody(teff_k: float, wavelength_nm: np.ndarray) -> np.ndarray:
    """Planck F_λ shape at ``teff_k`` (arbitrary normalization)."""
    lam_m = np.asarray(wavelength_nm, dtype=float) * 1e-9
    c2 = 1.438776877e-2  # h c / k_B, m K
    with np.errstate(over="ignore"):
        return 1.0 / (lam_m**5 * np.expm1(c2 / (lam_m * teff_k)))


@dataclass(frozen=True)
class Spectrum:
    """A stellar spectrum shape and its label."""

    label: str
    wavelength_nm: np.ndarray = field(repr=False)
    flux: np.ndarray = field(repr=False)
    #: For grid spectra: the two models and the weight of the first (F = w F1 + (1-w) F2).
    components: tuple[tuple[float, float], ...] = ()


_ASCII_NAME = re.compile(r"fp00t(\d+)g45k2.*\.txt$")


class KuruczGrid:
    """Kurucz model spectra at log g = 4.5, [M/H] = 0, interpolated linearly in Teff.

    Parameters
    ----------
    directory
        A directory of Kurucz ASCII spectra, or a ``ck04models`` directory
        (with ``ckp00/``), or the ``grid`` folder that contains it.
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self._models: dict[float, Path] = {}
        self._loaded: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._kind = ""
        root = self.directory
        if (root / "ck04models").is_dir():
            root = root / "ck04models"
        if (root / "ckp00").is_dir():
            self._kind = "ck04models"
            for path in (root / "ckp00").glob("ckp00_*.fits"):
                self._models[float(path.stem.split("_")[1])] = path
        else:
            self._kind = "ascii"
            for path in root.glob("fp00t*g45k2*.txt"):
                match = _ASCII_NAME.search(path.name)
                if match:
                    self._models[float(match.group(1))] = path
        if len(self._models) < 2:
            raise InputError(
                "no Kurucz model grid here (expected fp00t*g45k2*.txt files or "
                "ck04models/ckp00/ckp00_*.fits)",
                file=str(directory),
            )
        self.teffs = np.array(sorted(self._models))

    @classmethod
    def locate(cls, directory: str | os.PathLike | None = None) -> KuruczGrid | None:
        """The grid in ``directory``, else ``$POLSTD_SPECTRA``, else ``$PYSYN_CDBS/grid/ck04models``; None if none."""
        if directory is not None:
            return cls(directory)
        for candidate in (
            os.environ.get("POLSTD_SPECTRA"),
            os.path.join(os.environ["PYSYN_CDBS"], "grid", "ck04models")
            if os.environ.get("PYSYN_CDBS")
            else None,
        ):
            if candidate and Path(candidate).is_dir():
                return cls(candidate)
        return None

    @property
    def description(self) -> str:
        return f"Kurucz {self._kind} grid ({self.directory}), log g 4.5, [M/H] 0"

    def model(self, teff: float) -> tuple[np.ndarray, np.ndarray]:
        """Wavelength (nm) and flux of the grid model at exactly ``teff``."""
        if teff not in self._loaded:
            path = self._models[teff]
            if self._kind == "ascii":
                data = np.loadtxt(path)
                wavelength_nm, flux = data[:, 0] / 10.0, data[:, 1]
            else:
                from astropy.table import Table

                table = Table.read(path)
                wavelength_nm = np.asarray(table["WAVELENGTH"], dtype=float) / 10.0
                flux = np.asarray(table["g45"], dtype=float)
            self._loaded[teff] = (wavelength_nm, flux)
        return self._loaded[teff]

    def bracket(self, teff: float) -> tuple[tuple[float, float], ...]:
        """The neighbouring grid Teffs and their weights; Teff outside the grid takes its edge model."""
        teffs = self.teffs
        if teff <= teffs[0]:
            return ((float(teffs[0]), 1.0),)
        if teff >= teffs[-1]:
            return ((float(teffs[-1]), 1.0),)
        upper = int(np.searchsorted(teffs, teff))
        t1, t2 = float(teffs[upper - 1]), float(teffs[upper])
        weight = (t2 - teff) / (t2 - t1)
        return ((t1, weight), (t2, 1.0 - weight))

    def spectrum(self, teff: float) -> Spectrum:
        """The model spectrum at ``teff`` (linear interpolation between the neighbouring models)."""
        parts = self.bracket(teff)
        wavelength = self.model(parts[0][0])[0]
        flux = np.sum([w * np.interp(wavelength, *self.model(t)) for t, w in parts], axis=0)
        label = (
            "Kurucz "
            + (
                f"{parts[0][0]:.0f} K"
                if len(parts) == 1
                else f"{teff:.0f} K (from {parts[0][0]:.0f}/{parts[1][0]:.0f} K)"
            )
            + " log g 4.5 [M/H] 0"
        )
        return Spectrum(label, wavelength, flux, parts)


def stellar_spectrum(teff: float, grid: KuruczGrid | None) -> Spectrum:
    """A Kurucz spectrum when a grid is given, else a blackbody."""
    if grid is not None:
        return grid.spectrum(teff)
    wavelength = np.geomspace(90.0, 30000.0, 4000)
    return Spectrum(f"blackbody {teff:.0f} K", wavelength, blackbody(teff, wavelength))
