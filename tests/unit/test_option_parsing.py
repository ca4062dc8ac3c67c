"""--noise-cal and --exposure-s: one value for the three calibrators, or one each (weak star first)."""

import pytest

from polstd.budget.configuration import parse_exposures, parse_noise_cal
from polstd.errors import InputError


@pytest.mark.parametrize("parse", [parse_noise_cal, parse_exposures])
def test_one_value_or_three(parse):
    assert parse(None) is None
    assert parse("0.2") == 0.2
    assert parse("0.1, 0.2,0.3") == (0.1, 0.2, 0.3)
    with pytest.raises(InputError, match="give one value or three"):
        parse("0.1,0.2")
    with pytest.raises(InputError, match="or three"):
        parse("many")
