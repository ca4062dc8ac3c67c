"""Separations and position angles (astropy's formulas) on hand-checkable cases."""

import numpy as np
import pytest

from polstd.sky import angular_separation_arcsec, position_angle_deg


def test_separation_and_position_angle_by_hand():
    assert angular_separation_arcsec(10.0, 20.0, 10.0, 21.0) == pytest.approx(3600.0)
    assert angular_separation_arcsec(0.0, 0.0, 180.0, 0.0) == pytest.approx(180 * 3600.0)
    assert angular_separation_arcsec(0.0, 89.9999, 180.0, 89.9999) == pytest.approx(
        0.72, rel=1e-4
    )  # across the pole
    assert position_angle_deg(10.0, 20.0, 10.0, 21.0) == pytest.approx(0.0)  # north
    assert position_angle_deg(10.0, 0.0, 11.0, 0.0) == pytest.approx(90.0)  # east
    assert position_angle_deg(10.0, 0.0, 9.0, 0.0) == pytest.approx(270.0)  # west, in [0, 360)
    assert np.shape(angular_separation_arcsec(np.zeros(3), np.zeros(3), 1.0, 1.0)) == (3,)
