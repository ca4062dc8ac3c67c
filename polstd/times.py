"""Times and dates: the one parser of every time polstd reads, and the one format of every time it writes.

* Every time is stored and computed in **UTC**.  :func:`parse_utc` reads ISO
  8601 (``2026-12-01T12:34:56``, with ``Z`` or an offset such as ``+09:00``;
  without a zone the time is taken as UTC) and returns an aware UTC datetime:
  an offset is converted, never dropped.
* Every time written (JSON, tables, files) is ISO 8601 with ``Z``
  (:func:`iso_utc`), so its scale is never in doubt.
"""

from __future__ import annotations

import datetime as dt

from polstd.errors import InputError

#: The dates and times a measurement, a frame or an epoch may carry: from the first photographic
#: polarimetry to well past the mission (outside, the dates are typing errors; year 1 or 9999 overflowed the
#: arithmetic of a night's date).
EARLIEST_EPOCH = dt.datetime(1800, 1, 1, tzinfo=dt.UTC)
LATEST_EPOCH = dt.datetime(2200, 12, 31, 23, 59, 59, tzinfo=dt.UTC)


def parse_utc(
    text: str | dt.datetime, *, field: str, file: str | None = None, line: int | None = None
) -> dt.datetime:
    """An ISO 8601 date/time as an aware UTC datetime (UTC when no zone is given).

    Raises
    ------
    InputError
        Naming ``field`` (and ``file:line`` when given) when the text is not an ISO date/time.
    """
    if isinstance(text, dt.datetime):
        value, raw = text, text.isoformat()
    else:
        raw = str(text).strip()
        try:
            value = dt.datetime.fromisoformat(raw[:-1] + "+00:00" if raw.endswith(("Z", "z")) else raw)
        except ValueError:
            raise InputError(
                f"not an ISO 8601 date/time (UTC unless a zone is given, e.g. 2026-12-01T12:34:56Z): {raw!r}",
                file=file,
                line=line,
                field=field,
            ) from None
    try:
        value = value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)
    except OverflowError:  # year 1 or 9999 with an offset
        value = EARLIEST_EPOCH - dt.timedelta(days=1) if value.year < 1800 else LATEST_EPOCH + dt.timedelta(1)
    if not EARLIEST_EPOCH <= value <= LATEST_EPOCH:
        raise InputError(
            f"must be between {EARLIEST_EPOCH:%Y-%m-%d} and {LATEST_EPOCH:%Y-%m-%d} (UTC), got {raw!r}",
            file=file,
            line=line,
            field=field,
        )
    return value


def parse_date(text: str | dt.date | None, *, field: str, default: dt.date | None = None) -> dt.date:
    """An ISO date (``YYYY-MM-DD``), or ``default`` when the text is None."""
    if text is None:
        if default is None:
            raise InputError("a date is needed", field=field)
        return default
    if isinstance(text, dt.datetime):
        return parse_utc(text, field=field).date()
    if isinstance(text, dt.date):
        return text
    try:
        return dt.date.fromisoformat(str(text).strip())
    except ValueError:
        raise InputError(f"not an ISO date (YYYY-MM-DD): {text!r}", field=field) from None


def iso_utc(value: dt.datetime | None, timespec: str = "seconds") -> str | None:
    """``2026-12-01T12:34:56Z``: an aware datetime in UTC with its scale written out (None stays None)."""
    if value is None:
        return None
    if value.tzinfo is None:  # SQLite returns naive datetimes for what was stored as UTC
        value = value.replace(tzinfo=dt.UTC)
    return value.astimezone(dt.UTC).replace(tzinfo=None).isoformat(timespec=timespec) + "Z"


def iso_jd(jd: float, timespec: str = "minutes") -> str:
    """A Julian date (UTC) as ISO 8601 with ``Z``."""
    from astropy.time import Time

    when = Time(jd, format="jd", scale="utc").to_datetime(timezone=dt.UTC)
    text = iso_utc(when, timespec=timespec)
    assert text is not None  # a datetime always has an ISO form
    return text


def add_months(day: dt.date, months: int) -> dt.date:
    """The same day ``months`` later, clamped to the end of a shorter month (Oct 31 + 4 = Feb 28/29)."""
    import calendar

    index = day.month - 1 + months
    year, month = day.year + index // 12, index % 12 + 1
    return dt.date(year, month, min(day.day, calendar.monthrange(year, month)[1]))
