"""Sexagesimal positions: the one parser against hand-written degrees and against astropy's Angle on a real catalog."""

import warnings

import numpy as np
import pytest
from astropy import units as u
from astropy.coordinates import Angle
from astropy.table import Table
from helpers import shared_file

from polstd.catalog.readers import read_any_table, sexagesimal_degrees

CELLS = {
    "12 30 15.5": (187.56458333333333, 12.504305555555556),
    "-00 30 00": (-7.5, -0.5),  # the sign of a zero degree
    "-05:12:33": (-78.1375, -5.2091666666666665),
    "1 2": (15.5, 1.0333333333333334),
    "3": (45.0, 3.0),
    "  7 8 9 ": (107.0375, 7.135833333333333),
    "12h30m": (187.5, 187.5),  # astropy's parser (its h says hours)
    "abc": (np.nan, np.nan),
    "": (np.nan, np.nan),
    "12 61 00": (np.nan, np.nan),  # minutes out of range
    "12 30 15.5 1": (np.nan, np.nan),
}


def _column(cells):
    return Table({"x": np.array(cells, dtype=object)})["x"]


@pytest.mark.parametrize("unit, k", [(u.hourangle, 0), (u.deg, 1)])
def test_sexagesimal_cells(unit, k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = sexagesimal_degrees(_column([*CELLS, None]), unit)
    expected = [v[k] for v in CELLS.values()] + [np.nan]
    np.testing.assert_allclose(got, expected, rtol=1e-15, atol=0)


def test_a_real_catalogs_positions_are_astropys():
    table, _ = read_any_table(shared_file("literature/heiles2000.csv"))
    for column, unit in (("RA (J2000)", u.hourangle), ("Dec (J2000)", u.deg)):
        expected = [Angle(str(t).strip().replace(":", " "), unit=unit).deg for t in table[column]]
        np.testing.assert_allclose(sexagesimal_degrees(table[column], unit), expected, rtol=0, atol=1e-9)
