"""The ASGI application: routers, errors as JSON (API) or pages, the access log, upload limits, health."""

from __future__ import annotations

import json
import logging
import os
import time
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from polstd.errors import (
    DatabaseStateError,
    InputError,
    NotFoundError,
    PermissionDeniedError,
    PolstdError,
    as_request_fields,
)
from polstd.web.auth import CSRF_COOKIE, CatalogCache, LoginLimiter

HERE = Path(__file__).parent
access_log = logging.getLogger("polstd.web.access")


def _status(exc: PolstdError) -> int:
    if isinstance(exc, PermissionDeniedError):
        return 401 if exc.needs_account else 403
    if isinstance(exc, NotFoundError):
        return 404
    if isinstance(exc, InputError):
        return 422
    if isinstance(exc, DatabaseStateError):
        return 503
    return 400


def _error_response(request: Request, status: int, message: str, field: str | None = None):
    if request.url.path.startswith("/api/") or "text/html" not in request.headers.get("accept", ""):
        return JSONResponse({"error": as_request_fields(message), "field": field}, status_code=status)
    from polstd.web.pages import error_page

    return error_page(request, status, message)


def _install_errors(app: FastAPI) -> None:
    @app.exception_handler(PolstdError)
    async def polstd_error(request: Request, exc: PolstdError):
        return _error_response(request, _status(exc), str(exc), getattr(exc, "field", None))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError):
        first = _telling_error(exc.errors())
        field = ".".join(str(p) for p in first.get("loc", ())[1:] if not _union_member(p)) or None
        return _error_response(
            request, 422, f"{field + ': ' if field else ''}{first.get('msg', 'invalid')}", field
        )


def _union_member(part) -> bool:
    """A location part that names a member of a union type (``float``, ``list[float]``), not a field."""
    return isinstance(part, str) and (part in ("float", "int", "str", "bool") or "[" in part)


def _telling_error(errors) -> dict:
    """Of pydantic's errors, the one that says most: a value's own problem (too long, not finite, out of
    range) before "is not of this union member's type"."""
    if not errors:
        return {}
    return min(errors, key=lambda e: e.get("type", "").endswith("_type") or e.get("type") == "literal_error")


class UploadLimit:
    """413 for a request body over the limit: at once from Content-Length, else as soon as the streamed
    (chunked) body passes it; the rest is never read. The application then sees the client leave, and what it
    would answer is dropped (a form parser that met the end of the body answered 400 before)."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers", [])).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            return await self._refuse(send)
        seen, refused = 0, False

        async def limited_receive():
            nonlocal seen, refused
            if refused:
                return {"type": "http.disconnect"}
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > self.max_bytes:
                refused = True
                await self._refuse(send)
                return {"type": "http.disconnect"}
            return message

        async def send_unless_refused(message):
            if not refused:
                await send(message)

        try:
            await self.app(scope, limited_receive, send_unless_refused)
        except Exception:
            if not refused:  # what the application raised because the body ended is not an error
                raise

    async def _refuse(self, send):
        body = json.dumps(
            {"error": f"the request is over {self.max_bytes // 2**20} MB (--max-upload-mb)"}
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [(b"content-type", b"application/json"), (b"connection", b"close")],
            }
        )
        await send({"type": "http.response.body", "body": body})


class AccessLog:
    """One JSON line per request on the ``polstd.web.access`` log (method, path, status, ms, client, user), and the
    CSRF cookie a page asked for (``request.state.new_csrf``) set on its response.

    A plain ASGI middleware: Starlette's ``BaseHTTPMiddleware`` cost 0.8 ms a request (a task and a stream per
    response)."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        start = time.perf_counter()
        state = scope.setdefault("state", {})  # what request.state of the handlers writes into
        status = {"code": 500}

        async def send_with_cookie(message):
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                new_csrf = state.get("new_csrf")
                if new_csrf is not None:
                    message = {
                        **message,
                        "headers": [*message.get("headers", []), _csrf_cookie(scope, new_csrf)],
                    }
            await send(message)

        try:
            await self.app(scope, receive, send_with_cookie)
        finally:
            user = state.get("user")
            client = scope.get("client")
            access_log.info(
                json.dumps(
                    {
                        "method": scope["method"],
                        "path": scope["path"],
                        "status": status["code"],
                        "ms": round(1000 * (time.perf_counter() - start), 1),
                        "client": client[0] if client else None,
                        "user": None if user is None else user.name,
                    }
                )
            )


def _csrf_cookie(scope, token: str) -> tuple[bytes, bytes]:
    """The ``set-cookie`` header of the double-submit CSRF cookie (Starlette writes it)."""
    carrier = Response()
    carrier.set_cookie(
        CSRF_COOKIE, token, httponly=True, samesite="strict", secure=scope.get("scheme") == "https"
    )
    return next((k, v) for k, v in carrier.raw_headers if k == b"set-cookie")


#: How often (seconds) Python hands its interpreter lock from a running thread to a waiting one, in a server
#: process.  A page waits on the database several times and needs the lock back after each wait; at
#: Python's default (5 ms) it queued behind the threads rendering other pages, and the star pages' p95 under
#: load was 20 % longer (bench/bench_service.py).
SERVER_SWITCH_INTERVAL_S = 0.0005


def configure_server_process() -> None:
    """Tune the process that answers requests (``polstd serve``'s, or each of its ``--processes``): called by
    the servers' entry points, never by :func:`create_app`, which leaves its caller's process as it is."""
    import sys

    sys.setswitchinterval(SERVER_SWITCH_INTERVAL_S)


def _limit_request_threads(threads: int) -> None:
    """The threads this server's event loop runs its (synchronous) request handlers in: as many as the
    database pool keeps connections for."""
    import anyio.to_thread

    anyio.to_thread.current_default_thread_limiter().total_tokens = threads


def build_app(settings) -> FastAPI:
    from polstd import __version__
    from polstd.services.database import open_catalog, shipped_revision
    from polstd.web.settings import SERVICE_CONNECTIONS
    from polstd.web.worker import JobWorker

    engine, _ = open_catalog(settings.url, pool_size=settings.request_threads + SERVICE_CONNECTIONS)
    shipped = (
        shipped_revision()
    )  # the migrations this server was installed with: read once, not per health check

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        _limit_request_threads(settings.request_threads)
        worker = JobWorker(engine, settings) if settings.run_jobs else None
        app.state.worker = worker
        if worker is not None:
            worker.start()
        try:
            yield
        finally:
            if worker is not None:
                worker.stop()
            engine.dispose()

    app = FastAPI(
        title="polstd",
        version=__version__,
        summary="Polarimetric standard stars and calibration budgets of the Roman CGI",
        openapi_url="/api/openapi.json",
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.engine, app.state.settings, app.state.worker = engine, settings, None
    app.state.limiter = LoginLimiter(settings.login_attempts, settings.login_window_s)
    app.state.catalog = CatalogCache()
    app.state.design_factory = None  # made on first use (polstd.web.auth.design_factory)
    _install_errors(app)
    app.add_middleware(AccessLog)
    app.add_middleware(UploadLimit, max_bytes=int(settings.max_upload_mb * 2**20))
    app.mount("/static", StaticFiles(directory=HERE / "static"), name="static")

    from polstd.web.api import router as api_router
    from polstd.web.pages import router as pages_router

    app.include_router(api_router, prefix="/api/v1")
    app.include_router(pages_router)

    @app.get("/healthz", include_in_schema=False)
    def healthz():
        from polstd.services.database import database_health

        database = database_health(engine, shipped)
        worker = app.state.worker
        if worker is not None:
            jobs = worker.status()
        elif settings.jobs_in_supervisor:
            jobs = {
                "running": None,
                "error": None,
                "runner": "the process that started this one (--processes)",
            }
        else:
            jobs = {"running": False, "error": "jobs are run by another server (--no-jobs)"}
        ok = database["reachable"] and database["current"] and (worker is None or jobs["running"])
        body = {"ok": ok, "database": database, "jobs": jobs, "process": os.getpid()}
        return JSONResponse(body, status_code=200 if ok else 503)

    @app.get("/api/docs", response_class=HTMLResponse, include_in_schema=False)
    def api_docs(request: Request):
        from polstd.web.pages import render, request_fields

        return render(request, "api_docs.html", {"schema": app.openapi(), "request_fields": request_fields})

    return app
