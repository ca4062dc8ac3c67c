"""Carry the CGI throughput curves and EXCAM constants from a cgi-eetc checkout into polstd's data file.

Usage::

    git clone https://github.com/nasa-jpl/cgi-eetc && git -C cgi-eetc checkout f7a5f75
    python docs/sources/carry_cgi_eetc.py cgi-eetc polstd/exposure/cgi_instrument.json

Numbers only: every curve is read from its file in the checkout, resampled linearly onto polstd's 1 nm grid
(450-1000 nm) and written with the repository, commit, file and licence it came from.  No code of cgi-eetc is
used or copied; the formulas polstd applies to these numbers are in :mod:`polstd.exposure`.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

GRID_NM = np.arange(450.0, 1000.5, 1.0)
REPOSITORY = "nasa-jpl/cgi-eetc"
LICENCE = "Apache-2.0 (LICENSE.txt of the repository)"

#: polstd's curve name -> (file in the checkout, wavelength unit, transmission in percent?, outside the file)
CURVES = {
    "hrc": ("eetc/thptcurves/static_optics/hrc.txt", "AA", False, "edge"),
    "IOI-8-8732R": ("eetc/thptcurves/static_optics/IOI-8-8732R8deg.txt", "AA", False, "edge"),
    "IOI-6-8648R": ("eetc/thptcurves/static_optics/IOI-6-8648R8deg.txt", "AA", False, "edge"),
    "IOI-8-8380R": ("eetc/thptcurves/static_optics/IOI-8-8380R8deg.txt", "AA", False, "edge"),
    "1MM48-009": ("eetc/thptcurves/static_optics/1MM48-009.txt", "AA", False, "edge"),
    "1MM48-008": ("eetc/thptcurves/static_optics/1MM48-008.txt", "AA", False, "edge"),
    "IOI-8-8261R": ("eetc/thptcurves/static_optics/IOI-8-8261R8deg.txt", "AA", False, "edge"),
    "IOI-6-8763R": ("eetc/thptcurves/static_optics/IOI-6-8763R8deg.txt", "AA", False, "edge"),
    "IOI-8-8431R": ("eetc/thptcurves/static_optics/IOI-8-8431R8deg.txt", "AA", False, "edge"),
    "qe_excam": ("eetc/thptcurves/qe/e2v_excam.txt", "AA", False, "edge"),
    "spam_lsam_nfov": ("eetc/thptcurves/spam_lsam/open_spam_nfov_lsam.txt", "AA", False, "edge"),
    "spam_lsam_wfov": ("eetc/thptcurves/spam_lsam/wfov_spam_wfov_lsam.txt", "AA", False, "edge"),
    "fpam_open_12": ("eetc/thptcurves/fpam/open_12.txt", "AA", False, "edge"),
    "fpam_open_34": ("eetc/thptcurves/fpam/open_34.txt", "AA", False, "edge"),
    "fpam_nd225": ("eetc/thptcurves/fpam/nd225.txt", "AA", False, "edge"),
    "fpam_nd475": ("eetc/thptcurves/fpam/nd475.txt", "AA", False, "edge"),
    "fsam_open": ("eetc/thptcurves/fsam/open.txt", "AA", False, "edge"),
    "dpam_wol0": ("eetc/thptcurves/dpam/wol0.txt", "AA", False, "edge"),
    "dpam_wol45": ("eetc/thptcurves/dpam/wol45.txt", "AA", False, "edge"),
    "dpam_imaging_lens": ("eetc/thptcurves/dpam/imaging_lens.txt", "AA", False, "edge"),
    "cfam_1F": ("eetc/flux_grid_generation/cfam_filter_curves/1F.csv", "nm", True, "zero"),
    "cfam_2F": ("eetc/flux_grid_generation/cfam_filter_curves/2F.csv", "nm", True, "zero"),
    "cfam_3F": ("eetc/flux_grid_generation/cfam_filter_curves/3F.csv", "nm", True, "zero"),
    "cfam_4F": ("eetc/flux_grid_generation/cfam_filter_curves/4F.csv", "nm", True, "zero"),
    "johnson_V": ("eetc/flux_grid_generation/astro_filters/Generic_Johnson.V.txt", "AA", False, "zero"),
}

#: The telescope and CGI coatings of cgi-eetc's ``excam_imaging`` mode (eetc/config/thpt_configs.yaml), in order.
EXCAM_IMAGING_KEY = "excam_imaging"


def read_curve(path: Path, unit: str, percent: bool) -> tuple[np.ndarray, np.ndarray]:
    rows = []
    for line in path.read_text().splitlines():
        parts = line.replace(",", " ").split()
        if len(parts) < 2 or line.lstrip().startswith("#"):
            continue
        try:
            rows.append((float(parts[0]), float(parts[1])))
        except ValueError:
            continue  # a header line
    data = np.array(sorted(rows))
    wavelength = data[:, 0] / (10.0 if unit == "AA" else 1.0)
    return wavelength, data[:, 1] / (100.0 if percent else 1.0)


def resample(wavelength, values, outside: str) -> list[float]:
    if outside == "zero":
        out = np.interp(GRID_NM, wavelength, values, left=0.0, right=0.0)
    else:
        out = np.interp(GRID_NM, wavelength, values)
    return [float(f"{v:.6g}") for v in np.clip(out, 0.0, None)]


def main(checkout: str, output: str) -> None:
    root = Path(checkout)
    commit = subprocess.run(
        ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    config = root / "eetc" / "config"
    coatings = yaml.safe_load((config / "thpt_configs.yaml").read_text())[EXCAM_IMAGING_KEY]
    coating_files = yaml.safe_load((config / "thpt_coatings.yaml").read_text())
    excam = yaml.safe_load((config / "excam_config.yaml").read_text())
    sequences = yaml.safe_load((config / "sequences.yaml").read_text())
    vega = yaml.safe_load((config / "vega_magnitude_zeropoints.yaml").read_text())["V"]
    curves = {}
    for name, (file, unit, percent, outside) in CURVES.items():
        wavelength, values = read_curve(root / file, unit, percent)
        curves[name] = {
            "file": file,
            "file_range_nm": [float(wavelength.min()), float(wavelength.max())],
            "outside_file": outside,
            "values": resample(wavelength, values, outside),
        }
    by_file = {Path(f).stem.replace("8deg", ""): n for n, (f, *_rest) in CURVES.items()}
    elements = []
    for element, coating in coatings.items():
        stem = Path(coating_files[coating]).stem.replace("8deg", "")
        elements.append(
            {"element": element, "curve": by_file.get(stem, "qe_excam" if coating == "qe_excam" else stem)}
        )
    data = {
        "source": {"repository": REPOSITORY, "commit": commit, "licence": LICENCE},
        "wavelength_nm": [float(x) for x in GRID_NM],
        "curves": curves,
        "excam_imaging_elements": elements,
        "excam": {k: excam[k] for k in sorted(excam) if k not in ("tol", "delta_constr", "gconst")},
        "excam_file": "eetc/config/excam_config.yaml",
        "psf_peak_fraction": {
            band: {
                "sequence": name,
                "value": sequences[name]["peak_flux_ratio_pix"],
                "file": "eetc/config/sequences.yaml",
            }
            for band, name in (
                ("1", "CGI_SEQ_NFOV_UNOCC_ASTROM_PHOTOM_PS_FLAT_1"),
                ("4", "CGI_SEQ_WFOV_UNOCC_ASTROM_PHOTOM_PS_4"),
            )
        },
        "collecting_area_cm2": {
            "value": 35895.212,
            "file": "eetc/flux_grid_generation/config/flux_grid_generate_input_params.yaml",
            "key": "ota_collecting_area",
        },
        "vega_v": {
            "flux0_erg_s_cm2_aa": vega["flux0"],
            "filter_width_aa": vega["filter_wid"],
            "file": "eetc/config/vega_magnitude_zeropoints.yaml",
        },
    }
    Path(output).write_text(json.dumps(data, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:3])
