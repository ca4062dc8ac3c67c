"""The CGI observing period, date ranges and daily time grids (UTC)."""

from __future__ import annotations

import datetime as dt

import numpy as np

from polstd.errors import InputError
from polstd.times import add_months, parse_date

#: The CGI observing period: 18 months from 2026-10-30, i.e. to 2028-04-30 (inclusive).
CGI_PERIOD_START = dt.date(2026, 10, 30)
CGI_PERIOD_MONTHS = 18
CGI_PERIOD_END = add_months(CGI_PERIOD_START, CGI_PERIOD_MONTHS)
#: The longest date range a visibility, roll table or plan covers (10 years: Roman's primary mission and its
#: extension; every day of it is computed).
MAX_RANGE_DAYS = 3653
#: The dates a range may name (the years of polstd's Earth-orientation and ephemeris use).
EARLIEST_DATE, LATEST_DATE = dt.date(1950, 1, 1), dt.date(2100, 12, 31)


def date_range(
    start: str | dt.date | None = None, end: str | dt.date | None = None
) -> tuple[dt.date, dt.date]:
    """The requested dates; by default the CGI observing period (and 18 months from a given start)."""
    first = parse_date(start, field="start", default=CGI_PERIOD_START)
    last = parse_date(end, field="end", default=add_months(first, CGI_PERIOD_MONTHS))
    if last <= first:
        raise InputError(f"must be after the start ({first}), got {last}", field="end")
    for name, day in (("start", first), ("end", last)):
        if not EARLIEST_DATE <= day <= LATEST_DATE:
            raise InputError(f"must be between {EARLIEST_DATE} and {LATEST_DATE}, got {day}", field=name)
    if (last - first).days > MAX_RANGE_DAYS:
        raise InputError(
            f"at most {MAX_RANGE_DAYS} days after the start ({first}), got {(last - first).days}", field="end"
        )
    return first, last


def daily_times(first: dt.date, last: dt.date):
    """0 h UTC of every day from first to last inclusive (astropy Time, scale UTC)."""
    from astropy import units as u
    from astropy.time import Time

    return Time(first.isoformat(), scale="utc") + np.arange((last - first).days + 1) * u.day


def day_of(first: dt.date, index: int) -> dt.date:
    """The date of day ``index`` of a daily grid that starts on ``first``."""
    return first + dt.timedelta(days=int(index))
