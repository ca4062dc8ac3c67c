"""What a request brings with it: who is asking (a bearer token or a session cookie) and may they, the CSRF
check of form posts, its unit of work, the server's catalog snapshot and the uploaded files."""

from __future__ import annotations

import hmac
import secrets
import threading
import time
from collections import deque
from typing import Any

from fastapi import Request
from starlette.concurrency import run_in_threadpool

from polstd.db import UnitOfWork
from polstd.errors import PermissionDeniedError
from polstd.services.accounts import require, user_for_token, web_session

SESSION_COOKIE = "polstd_session"
#: The double-submit cookie of the forms of a signed-out browser (the login form).
CSRF_COOKIE = "polstd_csrf"


#: The requests that only read: their units of work are read-only (:class:`polstd.db.UnitOfWork`).
READING_METHODS = frozenset({"GET", "HEAD"})


def uow(request: Request) -> UnitOfWork:
    """A unit of work on the service's database (one per use, never shared between requests); read-only for a
    GET (a page or a listing never writes, and the database refuses it if one tried)."""
    return UnitOfWork(request.app.state.engine, read_only=request.method in READING_METHODS)


def current_user(request: Request):
    """The caller's account (None when anonymous); a bad or revoked token is a 401, not anonymous."""
    if hasattr(request.state, "user"):
        return request.state.user
    user, session = None, None
    header = request.headers.get("authorization")
    if header:
        scheme, _, token = header.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise PermissionDeniedError("Authorization: use 'Bearer TOKEN'", needs_account=True)
        user = user_for_token(uow(request), token.strip())
        if user is None:
            raise PermissionDeniedError(
                "the token is unknown, revoked or its user disabled", needs_account=True
            )
    elif cookie := request.cookies.get(SESSION_COOKIE):
        session = web_session(uow(request), cookie)
        user = None if session is None else session.user
        if session is not None and request.url.path.startswith("/api/"):
            _check_api_csrf(request, session.csrf_token)
    request.state.user, request.state.web_session = user, session
    return user


#: The header a browser's script sends the session's CSRF token in (the pages' forms send it as a field).
CSRF_HEADER = "x-csrf-token"


def _check_api_csrf(request: Request, expected: str) -> None:
    """A write to the API authenticated by the session cookie (which a browser sends to this site whatever
    page made the request) must come from this site: the session's CSRF token in the ``X-CSRF-Token`` header,
    and no foreign ``Origin``. Bearer-token requests are not checked (no browser attaches a token by
    itself), nor reads."""
    if request.method in READING_METHODS:
        return
    origin = request.headers.get("origin")
    own = f"{request.url.scheme}://{request.url.netloc}"
    submitted = request.headers.get(CSRF_HEADER)
    if (
        (origin is not None and origin != own)
        or not submitted
        or not hmac.compare_digest(expected, submitted)
    ):
        raise PermissionDeniedError(
            "a write signed in by the session cookie needs the session's CSRF token in the X-CSRF-Token header "
            "and this site's Origin (or use a bearer token)"
        )


async def reader(request: Request) -> None:
    """Dependency of every read: open, unless the service is ``--private``.  A coroutine: FastAPI runs a
    plain function dependency in a worker thread, and every public page paid a thread's round trip to learn
    that it needs no account; the account of a private service is looked up in one (it reads the database)."""
    if not request.app.state.settings.private:
        return
    if await run_in_threadpool(current_user, request) is None:
        raise PermissionDeniedError("this service is private: sign in or send a token", needs_account=True)


def writer(request: Request):
    """The account of a write (an observer or an admin)."""
    user = current_user(request)
    require(user, "write")
    return user


def admin(request: Request):
    user = current_user(request)
    require(user, "admin")
    return user


def design_factory(request: Request):
    """The server's band-design factory (filters, spectra and band weights loaded once per process, not per
    star page)."""
    state = request.app.state
    if state.design_factory is None:
        from polstd.polarimetry.star_fits import make_design_factory

        state.design_factory = make_design_factory()
    return state.design_factory


def catalog_snapshot(request: Request):
    """The server's current catalog snapshot (:class:`CatalogCache`)."""
    return request.app.state.catalog.snapshot(uow(request))


def uploaded(files) -> list[tuple[str, bytes]]:
    """(client file name, content) of each uploaded file; a form's empty file field is not a file."""
    return [(f.filename, f.file.read()) for f in files if f.filename]


def csrf_token(request: Request) -> str:
    """The token a page's forms carry: the session's when signed in, else the double-submit cookie's."""
    current_user(request)
    session = request.state.web_session
    if session is not None:
        return session.csrf_token
    token = request.cookies.get(CSRF_COOKIE) or getattr(request.state, "new_csrf", None)
    if token is None:
        token = request.state.new_csrf = secrets.token_urlsafe(24)
    return token


def check_csrf(request: Request, submitted: str | None) -> None:
    """403 unless a form post carries the page's CSRF token."""
    current_user(request)
    session = request.state.web_session
    expected = session.csrf_token if session is not None else request.cookies.get(CSRF_COOKIE)
    if not expected or not submitted or not hmac.compare_digest(expected, submitted):
        raise PermissionDeniedError(
            "the form's CSRF token is missing or wrong: reload the page and try again"
        )


class LoginLimiter:
    """At most ``attempts`` failed logins per client address and user name in ``window_s`` (per server
    process). An attempt is counted as a failure when it starts (:meth:`attempt`, one step under the lock:
    concurrent wrong passwords cannot all pass the check before the first is counted) and uncounted when it
    succeeds (:meth:`succeeded`)."""

    def __init__(self, attempts: int, window_s: float):
        self.attempts, self.window_s = attempts, window_s
        self._failures: dict[tuple[str, str], deque[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, key: tuple[str, str], now: float) -> deque[float]:
        failures = self._failures.setdefault(key, deque())
        while failures and now - failures[0] > self.window_s:
            failures.popleft()
        return failures

    def attempt(self, key: tuple[str, str]) -> float | None:
        """Count an attempt now, if allowed: its stamp (for :meth:`succeeded`), or None when refused."""
        with self._lock:
            now = time.monotonic()
            recent = self._recent(key, now)
            if len(recent) >= self.attempts:
                return None
            recent.append(now)
            return now

    def succeeded(self, key: tuple[str, str], stamp: float) -> None:
        """Uncount an attempt that signed in."""
        with self._lock:
            recent = self._failures.get(key)
            if recent is not None and stamp in recent:
                recent.remove(stamp)


class CatalogCache:
    """The server's :class:`~polstd.services.star_listing.CatalogSnapshot`: its version is checked at most
    every ``check_every_s`` (a page is at most that much behind a write), the snapshot rebuilt only when the
    version changed."""

    def __init__(self, check_every_s: float = 1.0):
        self.check_every_s = check_every_s
        self._snapshot: Any = None
        self._checked = -float("inf")
        self._lock = threading.Lock()

    def snapshot(self, unit_of_work):
        """The current snapshot.  One request at a time checks the version (and rebuilds after a write);
        the others meanwhile get the previous snapshot instead of waiting, unless there is none yet."""
        from polstd.services.star_listing import catalog_snapshot

        due = self._snapshot is None or time.monotonic() - self._checked >= self.check_every_s
        if not due:
            return self._snapshot
        if not self._lock.acquire(blocking=self._snapshot is None):
            return self._snapshot  # another request is checking: serve the previous one
        try:
            if self._snapshot is None or time.monotonic() - self._checked >= self.check_every_s:
                self._snapshot = catalog_snapshot(unit_of_work, self._snapshot)
                self._checked = time.monotonic()
            return self._snapshot
        finally:
            self._lock.release()
