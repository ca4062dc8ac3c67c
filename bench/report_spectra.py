"""Blackbody versus Kurucz spectra in the band averages: how much do the CGI predictions move?

For stars at several Teff, noiseless UBVRI (or VRI, as from HONIR) measurements
of a Serkowski-law star are made with the Kurucz spectrum, then fitted once
with the Kurucz spectrum and once with a blackbody of the same Teff; the
Band 1 and Band 4 predictions are compared.  The README quotes the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from polstd.catalog.published_comparison import spectrum_sensitivity
from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.passbands import FilterLibrary
from polstd.polarimetry.spectra import KuruczGrid

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--spectra", default=str(SHARED / "spectra" / "kurucz91_logg45"))
    args = parser.parse_args()
    library = FilterLibrary()
    kurucz = DesignFactory(library, KuruczGrid(args.spectra))
    blackbody = DesignFactory(library, None)
    print("Teff [K]  filters  λmax [nm]  p_B1 Kurucz  p_B1 BB  Δ [%]    p_B4 Kurucz  p_B4 BB  Δ [%]")
    for row in spectrum_sensitivity(kurucz, blackbody):
        print(
            f"{row['teff']:7.0f}  {row['filters']:7s}  {row['lambda_max']:9.0f}  {row['p1_kurucz']:11.4f}  "
            f"{row['p1_bb']:7.4f}  {row['d1_pct']:+6.2f}   {row['p4_kurucz']:11.4f}  {row['p4_bb']:7.4f}  "
            f"{row['d4_pct']:+6.2f}"
        )


if __name__ == "__main__":
    main()
