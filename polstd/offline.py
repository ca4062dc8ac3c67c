"""astropy without the network: bundled IERS data (astropy-iers-data), no downloads.

:func:`offline_astropy` switches IERS auto-download off only for the duration
of a computation (``iers.conf.set_temp``), so a user's own settings are left
alone; dates beyond the bundled tables are extrapolated by astropy (UT1−UTC
to the last known value), which is irrelevant at the precision polstd needs
(degrees for Sun angles, minutes for windows).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager


@contextmanager
def offline_astropy() -> Iterator[None]:
    """A block in which astropy uses only bundled IERS data and does not warn about its age."""
    from astropy.utils import iers
    from astropy.utils.exceptions import AstropyWarning

    with ExitStack() as stack:
        stack.enter_context(iers.conf.set_temp("auto_download", False))
        stack.enter_context(iers.conf.set_temp("auto_max_age", None))
        stack.enter_context(warnings.catch_warnings())
        warnings.simplefilter("ignore", AstropyWarning)
        warnings.filterwarnings("ignore", message=".*(dubious year|IERS|leap).*")
        yield
