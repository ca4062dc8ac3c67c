"""Band designs for many stars: filter × stellar spectrum weights, cached per model spectrum.

Band-average weights are linear in the stellar flux, and a Kurucz spectrum at
an intermediate Teff is the linear blend of two grid models, so the weights of
every (filter, grid model) pair are computed once and blended per star.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from polstd.errors import InputError
from polstd.polarimetry.passbands import CGI_BANDS, FilterLibrary, Passband
from polstd.polarimetry.serkowski import (
    BandDesign,
    monochromatic_design,
    passband_nodes,
    unnormalized_node_weights,
)
from polstd.polarimetry.spectra import KuruczGrid, TeffEstimate, blackbody, estimate_teff

N_NODES_FILTER = 24
N_NODES_TOP_HAT = 16
_BLACKBODY_GRID = np.geomspace(90.0, 30000.0, 4000)


#: The designs (about 1 kB each) and the spectrum labels a factory keeps: bounded whatever the number of
#: distinct Teffs.
MAX_CACHED_DESIGNS = 4096


class StarSpectrum(NamedTuple):
    """What a star's colour or spectral type gives its fit: the Teff estimate, the label of the spectrum
    stored with the fit, and the designs of the four CGI bands (shared by the stars of one Teff)."""

    teff: TeffEstimate
    label: str
    cgi_designs: dict[str, BandDesign]


@dataclass
class DesignFactory:
    """Builds :class:`BandDesign` objects for (filter, Teff) pairs.

    Attributes
    ----------
    library
        The filter library.
    grid
        A Kurucz grid, or None for blackbodies.
    """

    library: FilterLibrary
    grid: KuruczGrid | None = None
    _weights: dict[tuple[str, float], np.ndarray] = field(default_factory=dict, repr=False)
    _bands: dict[str, tuple[Passband, np.ndarray]] = field(default_factory=dict, repr=False)
    #: Designs made, by (Teff, filter): the stars of a catalog share a few Teffs (a spectral type, the
    #: default), and every star of an ingest asks for its filters' and the four CGI bands' designs.
    _designs: dict[tuple[float, str], BandDesign] = field(default_factory=dict, repr=False)
    #: Spectrum labels made, by Teff (bounded as the designs are).
    _labels: dict[float, str] = field(default_factory=dict, repr=False)
    #: Star spectra made, by (BP−RP, spectral type): a catalog's stars share a few hundred spectral types.
    _star_spectra: dict[tuple, StarSpectrum] = field(default_factory=dict, repr=False)

    def star_spectrum(self, bp_rp: float | None, spectral_type: str | None) -> StarSpectrum:
        """The spectrum of a star of colour ``bp_rp`` or type ``spectral_type`` (InputError when a CGI band's
        design cannot be made)."""
        key = (bp_rp, spectral_type)
        cached = self._star_spectra.get(key)
        if cached is None:
            teff = estimate_teff(bp_rp, spectral_type)
            cached = StarSpectrum(
                teff,
                f"{self.spectrum_label(teff.teff_k)}; Teff from {teff.method}",
                self.cgi_designs(teff.teff_k),
            )
            if len(self._star_spectra) >= MAX_CACHED_DESIGNS:
                self._star_spectra.clear()
            self._star_spectra[key] = cached
        return cached

    def spectrum_label(self, teff: float) -> str:
        """What spectrum a star at ``teff`` gets."""
        if teff not in self._labels:
            if len(self._labels) >= MAX_CACHED_DESIGNS:
                self._labels.clear()
            self._labels[teff] = self._spectrum_label(teff)
        return self._labels[teff]

    def _spectrum_label(self, teff: float) -> str:
        if self.grid is None:
            return f"blackbody {round(teff, -1):.0f} K"
        parts = self.grid.bracket(teff)
        models = "/".join(f"{t:.0f}" for t, _ in parts)
        return f"Kurucz log g 4.5 [M/H] 0, {teff:.0f} K (models {models} K)"

    def _unnormalized(self, passband: Passband, key_teff: float, flux_source) -> np.ndarray:
        key = (passband.name, key_teff)
        if key not in self._weights:
            wavelength, flux = flux_source()
            nodes = passband_nodes(passband, self._n_nodes(passband))
            self._weights[key] = unnormalized_node_weights(passband, wavelength, flux, nodes)
        return self._weights[key]

    @staticmethod
    def _n_nodes(passband: Passband) -> int:
        return N_NODES_TOP_HAT if passband.name.startswith("CGI_BAND") else N_NODES_FILTER

    def design(
        self, teff: float, filter_name: str | None = None, wavelength_nm: float | None = None
    ) -> BandDesign:
        """The design of a measurement through ``filter_name`` (or at ``wavelength_nm``) for a star at ``teff``."""
        if filter_name is None or filter_name == "mono":
            if wavelength_nm is None:
                raise InputError("a measurement needs a filter or a wavelength")
            return monochromatic_design(wavelength_nm)
        key = (teff, filter_name)
        if key not in self._designs:
            if len(self._designs) >= MAX_CACHED_DESIGNS:  # stars with BP−RP each have a Teff of their own
                self._designs.clear()
            self._designs[key] = self._filter_design(teff, filter_name)
        return self._designs[key]

    def _filter_design(self, teff: float, filter_name: str) -> BandDesign:
        if filter_name not in self._bands:
            passband = self.library.get(filter_name)
            self._bands[filter_name] = (passband, passband_nodes(passband, self._n_nodes(passband)))
        passband, nodes = self._bands[filter_name]
        if self.grid is None:
            # Blackbody shapes are cached at Teff rounded to 10 K (a 0.2 % Teff change moves band averages by
            # < 1e-4 of themselves).
            key_teff = float(round(teff, -1))
            weights = self._unnormalized(
                passband, key_teff, lambda: (_BLACKBODY_GRID, blackbody(key_teff, _BLACKBODY_GRID))
            )
        else:
            weights = np.sum(
                [
                    w * self._unnormalized(passband, t, lambda t=t: self.grid.model(t))
                    for t, w in self.grid.bracket(teff)
                ],
                axis=0,
            )
        total = weights.sum()
        if not total > 0:
            raise InputError(f"the stellar spectrum has no flux in {passband.name}")
        return BandDesign(passband.name, nodes, weights / total)

    def cgi_designs(self, teff: float) -> dict[str, BandDesign]:
        """Designs of the four CGI bands."""
        return {band: self.design(teff, f"CGI{band}") for band in CGI_BANDS}
