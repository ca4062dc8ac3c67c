"""Constructed Gaia DR3 archive results (the columns polstd's cross-match query returns), for the tests."""

import numpy as np
from astropy.table import Table

from polstd.sky import angular_separation_arcsec

COLUMNS = [
    "star_id",
    "match_radius_arcsec",
    "v_mag",
    "source_id",
    "ra",
    "dec",
    "ra_error",
    "dec_error",
    "pmra",
    "pmdec",
    "phot_g_mean_mag",
    "bp_rp",
    "ruwe",
    "parallax",
    "parallax_error",
    "separation_arcsec",
    "hip_source_id",
    "tyc_source_id",
]


def offset(ra0, dec0, east_arcsec, north_arcsec):
    """A position east/north of (ra0, dec0) by small offsets in arcsec."""
    return ra0 + east_arcsec / 3600.0 / np.cos(np.deg2rad(dec0)), dec0 + north_arcsec / 3600.0


def rows_for(star_id, centre, sources, radius=2.0, v_mag=np.nan, hip_source=0, tyc_source=0):
    """Archive rows for one star: ``sources`` are (source_id, east″, north″, G, BP−RP); consistent separations."""
    rows = []
    for source_id, east, north, g, bp_rp in sources:
        ra, dec = offset(*centre, east, north)
        separation = float(angular_separation_arcsec(*centre, ra, dec))
        rows.append(
            (
                star_id,
                radius,
                v_mag,
                source_id,
                ra,
                dec,
                0.02,
                0.03,
                5.0,
                -12.0,
                g,
                bp_rp,
                1.05,
                3.0,
                0.05,
                separation,
                hip_source,
                tyc_source,
            )
        )
    return rows


def result_for(star_ids, centres=None):
    """A constructed archive result: for each star a counterpart at 0.3″ and a neighbour 8″ from it, 2 mag
    fainter."""
    rows = []
    for k, star_id in enumerate(star_ids):
        centre = (10.0, -70.0) if centres is None else centres[k]
        rows += rows_for(
            star_id,
            centre,
            [(5_000_000_000 + k, 0.3, 0.0, 11.5, 0.9), (6_000_000_000 + k, 0.3, 8.0, 13.5, 1.1)],
        )
    return Table(rows=rows, names=COLUMNS)
