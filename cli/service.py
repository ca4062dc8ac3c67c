"""``polstd serve`` (the team service) and its accounts: ``polstd user ...``, ``polstd token ...``."""

from __future__ import annotations

import dataclasses
import sys
from typing import Annotated

import typer

from polstd.execution import DEFAULT_JOB_NICENESS, DEFAULT_REQUEST_THREADS, MAX_NICENESS
from polstd.json_text import strict_json
from polstd_cli.support import PolstdGroup, catalog_uow, state, stdout_console

user_app = typer.Typer(
    cls=PolstdGroup, help="Accounts of the team service (polstd serve).", no_args_is_help=True
)
token_app = typer.Typer(
    cls=PolstdGroup, help="API tokens of the team service's accounts.", no_args_is_help=True
)


def serve_command(
    ctx: typer.Context,
    host: Annotated[str, typer.Option(help="address to bind (127.0.0.1: this machine only)")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port")] = 8000,
    workers: Annotated[
        int,
        typer.Option(help="Dask workers of the LocalCluster started for the jobs (0: jobs in the server)"),
    ] = 1,
    scheduler: Annotated[
        str | None, typer.Option(help="run the jobs on the Dask cluster at this address")
    ] = None,
    private: Annotated[bool, typer.Option("--private", help="reading needs an account too")] = False,
    max_upload_mb: Annotated[float, typer.Option(help="largest request body, MB")] = 50.0,
    jobs: Annotated[
        bool, typer.Option("--jobs/--no-jobs", help="run jobs here (--no-jobs: another server does)")
    ] = True,
    processes: Annotated[
        int,
        typer.Option(
            help="server processes answering requests (on one port; more use more cores), the jobs run by "
            "the process that starts them"
        ),
    ] = 1,
    job_niceness: Annotated[
        int,
        typer.Option(
            min=0,
            max=MAX_NICENESS,
            help="niceness of the jobs' threads (0-19; not those of a --scheduler cluster): a long budget "
            "slows down rather than the pages",
        ),
    ] = DEFAULT_JOB_NICENESS,
    request_threads: Annotated[
        int,
        typer.Option(
            min=1,
            help="requests each server process works on at once (its database pool keeps as many "
            "connections open)",
        ),
    ] = DEFAULT_REQUEST_THREADS,
    max_realizations: Annotated[
        int, typer.Option(help="most realizations a budget or suggestion job may ask for")
    ] = 1_000_000,
    max_target_points: Annotated[int, typer.Option(help="most target points (LPFs × PAs) of a job")] = 36,
    max_queued_jobs: Annotated[int, typer.Option(help="most jobs one user may have queued or running")] = 5,
    max_triplets: Annotated[
        int | None,
        typer.Option(help="largest candidate pool (triplets) of a suggestion job [20,000,000]"),
    ] = None,
) -> None:
    """Serve the catalog: web pages, the HTTP API (/api/v1, schema at /api/openapi.json), accounts and jobs."""
    import logging

    from polstd.db.engine import resolve_database_url
    from polstd.errors import InputError
    from polstd.web import ServiceSettings

    if processes < 1:
        raise InputError(f"must be 1 or more, got {processes}", field="processes")
    settings = ServiceSettings(
        url=resolve_database_url(state(ctx).db_url),
        private=private,
        max_upload_mb=max_upload_mb,
        workers=0 if scheduler is not None else workers,
        scheduler=scheduler,
        run_jobs=jobs,
        job_niceness=job_niceness,
        request_threads=request_threads,
        max_realizations=max_realizations,
        max_target_points=max_target_points,
        max_queued_jobs=max_queued_jobs,
    )
    if max_triplets is not None:  # else the settings' default
        settings = dataclasses.replace(settings, max_triplets=max_triplets)
    from polstd.web.processes import check_port_free

    check_port_free(host, port)  # before saying it serves (and before the job thread starts)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s", stream=sys.stderr)
    typer.echo(f"polstd serving {settings.url.split('@')[-1]} on http://{host}:{port}/", err=True)
    if processes == 1:
        _serve_one(settings, host, port)
    else:
        _serve_many(settings, host, port, processes)


def _serve_one(settings, host: str, port: int) -> None:
    import uvicorn

    from polstd.web import create_app
    from polstd.web.app import configure_server_process

    configure_server_process()
    uvicorn.run(create_app(settings), host=host, port=port, access_log=False, log_level="warning")


def _serve_many(settings, host: str, port: int, processes: int) -> None:
    """``processes`` server processes on one port (:mod:`polstd.web.processes`: a listening socket each),
    each building its application from the settings in its environment; this process supervises them and
    runs the jobs (one job thread for the whole service, as with one process)."""
    import dataclasses
    import os

    from polstd.services.database import open_catalog
    from polstd.web.processes import serve_processes
    from polstd.web.worker import JobWorker

    served = dataclasses.replace(settings, run_jobs=False, jobs_in_supervisor=settings.run_jobs)
    os.environ.update(served.to_environment())  # the server processes are started with this environment
    worker = None
    if settings.run_jobs:
        engine, _ = open_catalog(settings.url)
        worker = JobWorker(engine, settings)
        worker.start()
    try:
        serve_processes(host, port, processes)
    finally:
        if worker is not None:
            worker.stop()
            worker.engine.dispose()


@user_app.command("add")
def user_add(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(metavar="NAME")],
    role: Annotated[
        str, typer.Option(help="observer (ingest, run, create sets) | admin (also accounts, deletions)")
    ],
    password_stdin: Annotated[
        bool, typer.Option("--password-stdin", help="read a password (for the web login) from standard input")
    ] = False,
) -> None:
    """Create an account; without --password-stdin it signs in with tokens only ('polstd token create')."""
    from polstd.services.accounts import add_user

    password = sys.stdin.readline().rstrip("\n") if password_stdin else None
    with catalog_uow(ctx) as uow:
        user = add_user(uow, name, role, password)
    stdout_console().print(
        f"user {user.name} ({user.role}) created" + ("" if password else "; sign in with a token")
    )


@user_app.command("list")
def user_list(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """The accounts."""
    from polstd.services.accounts import list_users
    from polstd.times import iso_utc

    with catalog_uow(ctx) as uow:
        users = [
            {
                "name": u.name,
                "role": u.role,
                "disabled": u.disabled,
                "password": u.has_password,
                "created_at": iso_utc(u.created_at),
            }
            for u in list_users(uow)
        ]
    if as_json:
        typer.echo(strict_json(users))
        return
    for u in users:
        stdout_console().print(
            f"{u['name']}  {u['role']}{'  DISABLED' if u['disabled'] else ''}  created {u['created_at']}"
        )


@user_app.command("disable")
def user_disable(ctx: typer.Context, name: Annotated[str, typer.Argument(metavar="NAME")]) -> None:
    """Disable an account (its tokens and sessions stop working; the audit log keeps its name)."""
    from polstd.services.accounts import disable_user

    with catalog_uow(ctx) as uow:
        disable_user(uow, name)
    stdout_console().print(f"user {name} disabled")


@token_app.command("create")
def token_create(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(metavar="NAME", help="the account")],
    label: Annotated[str | None, typer.Option(help="what the token is for")] = None,
) -> None:
    """A new API token for NAME, printed once, alone on the last line (only its hash is stored)."""
    from polstd.services.accounts import create_token

    with catalog_uow(ctx) as uow:
        token_id, token = create_token(uow, name, label)
    typer.echo(
        f"token {token_id} for {name} (shown once: keep it; 'polstd token revoke {name} --id {token_id}'):"
    )
    typer.echo(token)


@token_app.command("revoke")
def token_revoke(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(metavar="NAME", help="the account")],
    token_id: Annotated[int | None, typer.Option("--id", help="one token [all of NAME's]")] = None,
) -> None:
    """Revoke NAME's tokens (or one of them)."""
    from polstd.services.accounts import revoke_tokens

    with catalog_uow(ctx) as uow:
        count = revoke_tokens(uow, name, token_id)
    stdout_console().print(f"{count} token{'' if count == 1 else 's'} of {name} revoked")
