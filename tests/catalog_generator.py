"""A synthetic Panopoulou et al. (2025)-format table (seeded): the published size, with Heiles duplicates.

55,742 measurements of 42,482 stars, in the VizieR labels the loader reads
(Star, GaiaDR3, RAJ2000, DEJ2000, Pol (a fraction), e_Pol, PA, e_PA, Filter,
Ref, Gmag).  2,000 of the rows repeat Heiles (2000) stars with the same values
and Heiles as their original reference (the same measurement listed twice);
the other stars get 1-3 measurements in V, R or I from invented references.
"""

from __future__ import annotations

import csv

import numpy as np

from polstd.catalog.readers import read_heiles2000

N_MEASUREMENTS = 55_742
N_STARS = 42_482
N_HEILES_DUPLICATES = 2_000


def write_panopoulou_like(path, heiles_path, seed: int = 2025):
    rng = np.random.default_rng(seed)
    heiles, _ = read_heiles2000(heiles_path)
    duplicates = [heiles[i] for i in rng.choice(len(heiles), N_HEILES_DUPLICATES, replace=False)]
    rows = []
    for record in duplicates:
        m = record.measurements[0]
        rows.append(
            {
                "Star": record.names[0],
                "GaiaDR3": "",
                "RAJ2000": f"{record.ra:.6f}",
                "DEJ2000": f"{record.dec:.6f}",
                "Pol": f"{m.p / 100:.6f}",
                "e_Pol": f"{(m.p_err or 0.05) / 100:.6f}",
                "PA": f"{m.pa:.2f}",
                "e_PA": f"{m.pa_err or 5:.2f}",
                "Filter": "V",
                "Ref": "2000AJ....119..923H",
                "Gmag": "",
            }
        )
    remaining = N_MEASUREMENTS - len(rows)
    n_new = N_STARS - len(duplicates)
    counts = np.ones(n_new, dtype=int)
    counts[rng.choice(n_new, remaining - n_new, replace=False)] += 1  # some stars have two measurements
    ra = rng.uniform(0, 360, n_new)
    dec = np.rad2deg(np.arcsin(rng.uniform(-1, 1, n_new)))
    # Drawn from the range without building it (np.arange of 10**9 ids would be an 8 GB array).
    gaia = 10**15 + rng.choice(10**9, n_new, replace=False)
    for j in range(n_new):
        p0, pa0 = rng.uniform(0.05, 6.0), rng.uniform(0, 180)
        for n in range(counts[j]):
            band = ("V", "R", "I")[n % 3]
            factor = {"V": 1.0, "R": 0.97, "I": 0.88}[band]
            err = rng.uniform(0.02, 0.2)
            rows.append(
                {
                    "Star": f"Synthetic {j + 1}",
                    "GaiaDR3": str(gaia[j]),
                    "RAJ2000": f"{ra[j]:.6f}",
                    "DEJ2000": f"{dec[j]:.6f}",
                    "Pol": f"{abs(p0 * factor + err * rng.standard_normal()) / 100:.6f}",
                    "e_Pol": f"{err / 100:.6f}",
                    "PA": f"{(pa0 + rng.normal(0, 2)) % 180:.2f}",
                    "e_PA": "2.0",
                    "Filter": band,
                    "Ref": f"2020Synthetic{j % 81:02d}",
                    "Gmag": f"{rng.uniform(6, 16):.3f}",
                }
            )
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path
