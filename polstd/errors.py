"""Exceptions that carry a message meant for the user.

Anything derived from :class:`PolstdError` is a *user* error (bad input, an
unknown name, an impossible configuration): the command line prints its
message on one line and exits non-zero, without a traceback.  Every other
exception is a bug and is allowed to show its traceback.
"""

import re

#: A use case's advice names the command line's option ("give --allow-uncalibrated"); a service client sets
#: the request's field of the same name.
_ADVISED_OPTION = re.compile(r"\b(give|or|with) --([a-z][a-z0-9-]*)")


def as_request_fields(message: str) -> str:
    """A message as a service client reads it: the options it advises named as the request's fields.

    Parameters
    ----------
    message
        The use case's one-line message.

    Returns
    -------
    str
        The message with ``give --x-y`` as ``give the field "x_y"``.
    """
    return _ADVISED_OPTION.sub(lambda m: f'{m.group(1)} the field "{m.group(2).replace("-", "_")}"', message)


class PolstdError(Exception):
    """Base class of the errors whose message is shown to the user as is."""


class InputError(PolstdError):
    """An input value, option or file is invalid.

    Parameters
    ----------
    message
        What is wrong.
    file, line, field
        Where it is wrong, when known; they are prefixed to the message as
        ``FILE:LINE: field: message``.
    """

    def __init__(
        self, message: str, *, file: str | None = None, line: int | None = None, field: str | None = None
    ):
        self.file = file
        self.line = line
        self.field = field
        self.reason = message
        super().__init__(self.render())

    def render(self, field_names: dict[str, str] | None = None) -> str:
        """The message, with a library parameter named as the caller knows it (e.g. ``flat_pct`` → ``--flat``).

        Only errors about parameters (no file) are renamed: a file's field is a column name.
        """
        where = ""
        if self.file is not None:
            where = f"{self.file}:{self.line}: " if self.line is not None else f"{self.file}: "
        field = self.field
        if field is not None and self.file is None and field_names:
            field = field_names.get(field, field)
        if field is not None:
            where += f"{field}: "
        return where + self.reason


class NotFoundError(PolstdError):
    """A named object (star, calibrator set, budget run) does not exist."""


class GeometryError(PolstdError):
    """A calibration geometry is singular or too ill-conditioned to solve."""


class DatabaseStateError(PolstdError):
    """The database is not in a state the command can work with."""


class ConflictError(DatabaseStateError):
    """A concurrent writer got there first (a unique key it committed meanwhile); ``constraint`` names it."""

    def __init__(self, message: str, constraint: str | None = None):
        self.constraint = constraint
        super().__init__(message)


class LockTimeoutError(DatabaseStateError):
    """Another writer held the database for longer than the lock timeout."""


class PermissionDeniedError(PolstdError):
    """The caller is not signed in (``needs_account``) or their role may not do this."""

    def __init__(self, message: str, *, needs_account: bool = False):
        self.needs_account = needs_account
        super().__init__(message)
