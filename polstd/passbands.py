"""Passbands: the Roman CGI bands as top-hats.

The CGI bands are approximated, as in Mizuki et al. (2026), by top-hat
responses of 10 % fractional width centred on the band wavelengths below.
"""

from __future__ import annotations

from dataclasses import dataclass

from polstd.errors import InputError


@dataclass(frozen=True)
class TopHatBand:
    """A top-hat passband.

    Attributes
    ----------
    name
        Band label (``"1"`` .. ``"4"`` for the CGI bands).
    center_nm
        Central wavelength in nm.
    fractional_width
        Full width divided by the central wavelength.
    """

    name: str
    center_nm: float
    fractional_width: float = 0.10

    @property
    def lower_nm(self) -> float:
        """Blue edge in nm."""
        return self.center_nm * (1.0 - self.fractional_width / 2.0)

    @property
    def upper_nm(self) -> float:
        """Red edge in nm."""
        return self.center_nm * (1.0 + self.fractional_width / 2.0)


CGI_BANDS: dict[str, TopHatBand] = {
    "1": TopHatBand("1", 575.0),
    "2": TopHatBand("2", 660.0),
    "3": TopHatBand("3", 730.0),
    "4": TopHatBand("4", 825.0),
}


def cgi_band(band: int | str) -> TopHatBand:
    """The CGI band called ``band`` (1-4); a clear error for anything else."""
    key = str(band).strip()
    if key not in CGI_BANDS:
        raise InputError(f"unknown CGI band {band!r}: choose one of {', '.join(CGI_BANDS)}", field="band")
    return CGI_BANDS[key]
