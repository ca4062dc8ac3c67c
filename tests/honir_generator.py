"""Generate HONIR nights from known sky q, u: beam fluxes with photon noise (seeded).

The inverse of the reduction in polstd.honir.reduction: sky (q, u) → rotate by -θ0 → add
the instrumental polarization rotated by 2ρ → multiply by the efficiency →
beam fluxes ``o = N/2 (1 + q cos 4h + u sin 4h) g_o``, ``e = N/2 (1 - ...) g_e``
at HWP angle h, with Gaussian photon noise σ = sqrt(counts).
"""

from __future__ import annotations

import csv
import datetime as dt
from dataclasses import dataclass

import numpy as np

from polstd.honir.reduction import HWP_ANGLES, InstrumentConstants


@dataclass(frozen=True)
class TrueStar:
    name: str
    ra: float
    dec: float
    qu: dict[str, tuple[float, float]]  # band -> sky (q, u) in percent


def instrument_qu(q, u, constants: InstrumentConstants, rotator_deg: float):
    """Sky q, u (percent) as the instrument measures them."""
    c, s = np.cos(np.deg2rad(-2 * constants.pa_zero_deg)), np.sin(np.deg2rad(-2 * constants.pa_zero_deg))
    q, u = q * c - u * s, q * s + u * c
    cr, sr = np.cos(np.deg2rad(2 * rotator_deg)), np.sin(np.deg2rad(2 * rotator_deg))
    q, u = (
        q + constants.q_inst * cr - constants.u_inst * sr,
        u + constants.q_inst * sr + constants.u_inst * cr,
    )
    return q * constants.efficiency, u * constants.efficiency


def night_rows(
    stars,
    start: dt.datetime,
    rng,
    counts: float = 4e6,
    sets: int = 3,
    bands=("V", "R", "I"),
    constants: dict[str, InstrumentConstants] | None = None,
    rotator_deg: float = 0.0,
    with_coordinates: bool = True,
    cadence_s: float = 30.0,
):
    """Frame rows (dicts) of one night."""
    rows = []
    t = start
    for star in stars:
        for band in bands:
            q_sky, u_sky = star.qu[band]
            consts = (constants or {}).get(band, InstrumentConstants.identity(band))
            q, u = (x / 100.0 for x in instrument_qu(q_sky, u_sky, consts, rotator_deg))
            gain_o, gain_e = 1.0 + 0.05 * rng.standard_normal(), 1.0 + 0.05 * rng.standard_normal()
            for set_number in range(1, sets + 1):
                for hwp in HWP_ANGLES:
                    modulation = q * np.cos(np.deg2rad(4 * hwp)) + u * np.sin(np.deg2rad(4 * hwp))
                    o_true, e_true = (
                        counts / 2 * (1 + modulation) * gain_o,
                        counts / 2 * (1 - modulation) * gain_e,
                    )
                    o = o_true + np.sqrt(o_true) * rng.standard_normal()
                    e = e_true + np.sqrt(e_true) * rng.standard_normal()
                    row = {
                        "object": star.name,
                        "date_obs": t.strftime("%Y-%m-%dT%H:%M:%S"),
                        "band": band,
                        "set": set_number,
                        "hwp_deg": hwp,
                        "flux_o": f"{o:.3f}",
                        "flux_o_err": f"{np.sqrt(o):.3f}",
                        "flux_e": f"{e:.3f}",
                        "flux_e_err": f"{np.sqrt(e):.3f}",
                        "exptime": 60,
                        "rotator_deg": rotator_deg,
                    }
                    if with_coordinates:
                        row["ra"], row["dec"] = star.ra, star.dec
                    rows.append(row)
                    t += dt.timedelta(seconds=cadence_s)
    return rows


def write_rows(path, rows, comment: str | None = "generated HONIR night"):
    with open(path, "w", newline="") as handle:
        if comment:
            handle.write(f"# {comment}\n")
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def random_stars(n: int, rng, prefix: str = "HONIR test star") -> list[TrueStar]:
    stars = []
    for i in range(n):
        p, pa = rng.uniform(0.3, 6.0), rng.uniform(0, 180)
        qu = {}
        for band, factor in (("V", 1.0), ("R", 0.97), ("I", 0.88)):
            qu[band] = (p * factor * np.cos(np.deg2rad(2 * pa)), p * factor * np.sin(np.deg2rad(2 * pa)))
        stars.append(
            TrueStar(f"{prefix} {i + 1}", float(rng.uniform(0, 360)), float(rng.uniform(-80, 80)), qu)
        )
    return stars


def glass_c_night(folder, name: str = "glass-c-night.csv", day: int = 1):
    """A night of the built-in star Glass C in V, R and I (p ≈ 6.6 %), written to ``folder/name``."""
    qu = {band: (-1.9 * f, -6.3 * f) for band, f in (("V", 1.0), ("R", 0.97), ("I", 0.88))}
    star = TrueStar("Glass C", 165.798, -77.351, qu)
    rows = night_rows([star], dt.datetime(2026, 12, day, 11, 0), np.random.default_rng(day))
    return write_rows(folder / name, rows)
