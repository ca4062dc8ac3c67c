"""``/api/v1``: JSON, the same objects as the command line's ``--json`` (the same use cases make them)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, File, Form, Query, Request, Response, UploadFile

from polstd.web.auth import (
    admin,
    catalog_snapshot,
    current_user,
    design_factory,
    reader,
    uow,
    uploaded,
    writer,
)
from polstd.web.requests import BudgetBody, PlanBody, SetBody, SuggestBody, WatchBody

router = APIRouter(dependencies=[Depends(reader)])

#: The most stars one page of ``GET /stars`` lists, and the most names a repeated query parameter takes.
MAX_PAGE, MAX_LISTED = 1_000, 500


@router.get("/stars", summary="Search the catalog")
def stars(
    request: Request,
    search: str | None = None,
    selection: str | None = None,
    cls: Annotated[str | None, Query(alias="class")] = None,
    sample: str | None = None,
    band: str = "1",
    sort: str = "name",
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE, description=f"stars per page (at most {MAX_PAGE})")] = 50,
    offset: Annotated[int, Query(ge=0, description="stars skipped")] = 0,
) -> dict[str, Any]:
    """``{"total", "stars": [...]}``: search by any name, filter by saved selection, class (polarized, weak,
    intermediate in ``band``) and sample (faint, bright); ``sort`` by a column (``-`` first: descending)."""
    from polstd.services.star_listing import list_stars

    return list_stars(
        uow(request),
        snapshot=catalog_snapshot(request),
        search=search,
        selection=selection,
        cls=cls,
        sample=sample,
        band=band,
        sort=sort,
        limit=limit,
        offset=offset,
    )


@router.get("/stars/{name:path}", summary="One star (= polstd star NAME --json; the name may contain /)")
def star(request: Request, name: str) -> dict[str, Any]:
    from polstd.services.star_details import star_details

    return star_details(uow(request), name, factory=design_factory(request))


@router.get("/sets", summary="The calibrator sets (= polstd sets --json)")
def sets(request: Request, values: str | None = None) -> list[dict[str, Any]]:
    from polstd.services.set_values import summarize_sets

    return [s.to_dict() for s in summarize_sets(uow(request), values)]


@router.get("/sets/{name}", summary="One calibrator set (its entry of polstd sets --json)")
def one_set(request: Request, name: str, values: str | None = None) -> dict[str, Any]:
    from polstd.services.set_management import show_set

    return show_set(uow(request), name, values).to_dict()


@router.post("/sets", status_code=201, summary="Create a set (= polstd set create)")
def create_set(request: Request, body: SetBody, user=Depends(writer)) -> dict[str, Any]:
    """→ ``{"name", "warnings"}``."""
    from polstd.services.set_management import create_set_from

    return create_set_from(uow(request), body.model_dump(exclude_none=True), by=user.name)


@router.delete("/sets/{name}", status_code=204, summary="Delete a set (admin)")
def delete_set(request: Request, name: str, user=Depends(admin)) -> Response:
    from polstd.services.set_management import delete_set

    delete_set(uow(request), name, by=user.name)
    return Response(status_code=204)


@router.post("/sets/{name}/watch", summary="Watch a set or stop (= polstd set watch NAME [--off])")
def watch(request: Request, name: str, body: WatchBody, user=Depends(writer)) -> dict[str, Any]:
    """A watched set's saved budgets run again when an ingest moves a member's fit."""
    from polstd.services.watched_sets import watch_set

    return {"set": name, "watched": watch_set(uow(request), name, body.watched, by=user.name)}


def _limits(request: Request):
    return request.app.state.settings.limits


@router.post("/budgets", status_code=202, summary="Run a budget as a job (an account is needed)")
def submit_budget(request: Request, body: BudgetBody, user=Depends(writer)) -> dict[str, Any]:
    """→ ``{"job": ID}``; the finished job's ``result`` is ``polstd budget ... --json`` for the same inputs.
    The request is validated as the job will run it (the set, the band's values, every option, the
    server's ``--max-realizations`` and ``--max-target-points``): 422 naming the field otherwise."""
    from polstd.services.jobs import submit_budget as submit

    payload = body.model_dump(exclude_none=True)
    return {"job": submit(uow(request), payload, user.name, _limits(request))}


@router.get("/budgets", summary="Saved budget runs (= polstd budget list --json)")
def budgets(request: Request) -> list[dict[str, Any]]:
    from polstd.services.budget_listing import list_saved_runs

    return [r.to_dict() for r in list_saved_runs(uow(request))]


@router.get("/budgets/{run_id}", summary="A saved budget run (= polstd budget show ID --json)")
def budget(request: Request, run_id: int) -> dict[str, Any]:
    from polstd.services.budget_listing import saved_run_report

    return saved_run_report(uow(request), run_id)


@router.get("/jobs", summary="Jobs, newest first, a page at a time, without their results")
def jobs(
    request: Request,
    mine: Annotated[bool, Query(description="the caller's jobs only")] = False,
    limit: Annotated[int, Query(ge=1, le=200, description="jobs per page")] = 50,
    offset: Annotated[int, Query(ge=0, description="jobs skipped")] = 0,
) -> dict[str, Any]:
    """``{"total", "limit", "offset", "jobs": [...]}``; a job's ``result`` is at ``/jobs/{id}``."""
    from polstd.services.jobs import list_jobs

    user = current_user(request)
    if mine and user is None:
        return {"total": 0, "limit": limit, "offset": offset, "jobs": []}
    owner = user.name if mine and user is not None else None
    return list_jobs(uow(request), owner, limit=limit, offset=offset)


@router.get("/jobs/{job_id}", summary="A job: state, progress and, when done, its result")
def job(request: Request, job_id: int) -> dict[str, Any]:
    from polstd.services.jobs import get_job

    return get_job(uow(request), job_id)


@router.delete("/jobs/{job_id}", summary="Cancel a job (its owner or an admin)")
def cancel(request: Request, job_id: int) -> dict[str, Any]:
    from polstd.services.jobs import cancel_job, get_job

    cancel_job(uow(request), job_id, current_user(request))
    return get_job(uow(request), job_id)


@router.get("/audit", summary="The audit log (admin)")
def audit(request: Request, user=Depends(admin)) -> list[dict[str, Any]]:
    from polstd.services.accounts import audit_log

    return audit_log(uow(request))


@router.post("/nights", status_code=202, summary="Ingest a HONIR night as a job (= polstd ingest honir)")
def submit_night(
    request: Request,
    files: Annotated[list[UploadFile], File(description="the night's photometry or reduced q/u tables")],
    replace: Annotated[bool, Form()] = False,
    create_unknown: Annotated[bool, Form()] = False,
    constants: Annotated[str | None, Form()] = None,
    user=Depends(writer),
) -> dict[str, Any]:
    """Multipart: the files in ``files``; ``replace``, ``create_unknown``, ``constants`` as in the CLI.  The
    finished job's ``result`` is ``polstd ingest honir ... --json``; a bad file fails the job with the CLI's
    ``FILE:LINE: field: reason`` (the file named as uploaded) and leaves the catalog as it was."""
    from polstd.services.jobs import submit_night as submit

    job_id = submit(
        uow(request),
        uploaded(files),
        owner=user.name,
        replace=replace,
        create_unknown=create_unknown,
        constants=constants,
        limits=_limits(request),
    )
    return {"job": job_id}


@router.post("/ingest/measurements", status_code=202, summary="Ingest a measurement table as a job")
def submit_measurements(
    request: Request,
    file: Annotated[UploadFile, File(description="a CSV or ECSV table, one row per star and band")],
    source: Annotated[str | None, Form()] = None,
    reference: Annotated[str | None, Form()] = None,
    p_unit: Annotated[str | None, Form()] = None,
    user=Depends(writer),
) -> dict[str, Any]:
    """= ``polstd ingest measurements FILE --source --reference --p-unit`` (the job's ``result``)."""
    from polstd.services.jobs import submit_measurements as submit

    job_id = submit(
        uow(request),
        uploaded([file]),
        owner=user.name,
        source=source,
        reference=reference,
        p_unit=p_unit,
        limits=_limits(request),
    )
    return {"job": job_id}


@router.get("/nights", summary="Ingested nights (= polstd nights --json)")
def nights(request: Request) -> list[dict[str, Any]]:
    from polstd.services.night_listing import list_nights

    return list_nights(uow(request))


@router.get("/nights/{night}", summary="One night (= polstd night show DATE --json)")
def night(request: Request, night: str) -> dict[str, Any]:
    from polstd.services.night_listing import night_details

    return night_details(uow(request), night)


@router.get("/visibility", summary="When Roman or HONIR can observe (= polstd visibility ... --json)")
def visibility(
    request: Request,
    star: Annotated[
        list[str] | None,
        Query(max_length=MAX_LISTED, description=f"star names (repeat the parameter; at most {MAX_LISTED})"),
    ] = None,
    set_name: Annotated[str | None, Query(alias="set")] = None,
    selection: str | None = None,
    observatory: str = "roman",
    start: str | None = None,
    end: str | None = None,
) -> dict[str, Any]:
    """Exactly one of ``star``, ``set`` or ``selection``; ``observatory``: roman, honir or ``LAT,LON,ELEV_M``;
    ``start``/``end``: ISO dates (UTC; default the CGI period)."""
    from polstd import Catalog
    from polstd.errors import InputError

    if sum(x is not None and x != [] for x in (star, set_name, selection)) != 1:
        raise InputError("give exactly one of star, set or selection", field="star")
    target = set_name if set_name is not None else list(star or [])
    with Catalog.sharing(request.app.state.engine) as catalog:
        return catalog.visibility(target, observatory, start, end, selection=selection).to_dict()


#: The most realizations of a follow-up asked over HTTP (it runs in the request: 19 budgets).
MAX_WEB_FOLLOWUP_REALIZATIONS = 20_000


@router.get(
    "/sets/{name}/followup",
    summary="The HONIR follow-up that would lower the set's budget most (= polstd plan followup SET --json)",
)
def set_followup(
    request: Request,
    name: str,
    band: Annotated[int, Query(ge=1, le=4, description="CGI band")] = 1,
    goal_pp: Annotated[
        float | None, Query(gt=0, le=100, description="rank first what reaches this budget, pp")
    ] = None,
    start: Annotated[
        str | None, Query(description="first night of the HONIR period, YYYY-MM-DD [today]")
    ] = None,
    days: Annotated[int, Query(ge=1, le=730, description="length of the HONIR period, days")] = 365,
    realizations: Annotated[
        int,
        Query(
            ge=100,
            le=MAX_WEB_FOLLOWUP_REALIZATIONS,
            description=f"realizations of each budget (at most {MAX_WEB_FOLLOWUP_REALIZATIONS:,})",
        ),
    ] = 5_000,
) -> dict[str, Any]:
    from polstd.services.followup import FollowupRequest, followup

    return followup(
        uow(request),
        FollowupRequest(
            set_name=name, band=band, goal_pp=goal_pp, start=start, days=days, realizations=realizations
        ),
    )


@router.get(
    "/sets/{name}/rolls", summary="Per date, the members' rolls and cond(X) (= polstd roll SET --json)"
)
def rolls(
    request: Request,
    name: str,
    start: str | None = None,
    end: str | None = None,
    band: str = "1",
    axis_offset_deg: float = 0.0,
) -> dict[str, Any]:
    from polstd.services.visibility_queries import set_roll_table

    return set_roll_table(
        uow(request), name, start=start, end=end, band=band, axis_offset_deg=axis_offset_deg
    ).to_dict()


def _exported(write, suffix: str) -> bytes:
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory(prefix="polstd-export-") as folder:
        return Path(write(str(Path(folder) / f"export{suffix}"))).read_bytes()


@router.get("/exports/corgidrp", summary="corgidrp's standard-star file (= polstd export corgidrp)")
def export_corgidrp(
    request: Request,
    band: str = "1",
    set_names: Annotated[
        list[str] | None,
        Query(alias="set", max_length=MAX_LISTED, description="the sets (repeat the parameter)"),
    ] = None,
    values: str | None = None,
    allow_uncalibrated: bool = False,
) -> Response:
    """text/csv with its provenance header; ``set`` may repeat (default: the built-in sets)."""
    from polstd.services.exports import export_corgidrp as export

    content = _exported(
        lambda path: export(
            uow(request), band, path, set_names, values=values, allow_uncalibrated=allow_uncalibrated
        ),
        ".csv",
    )
    return Response(
        content,
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="polstd_corgidrp_band{band}.csv"'},
    )


@router.get("/exports/catalog", summary="The catalog as a table (= polstd export catalog)")
def export_catalog(request: Request, format: str = "ecsv", selection: str | None = None) -> Response:
    from polstd.services.exports import export_catalog as export

    suffix = {"ecsv": ".ecsv", "votable": ".xml", "parquet": ".parquet"}.get(format, ".ecsv")
    content = _exported(lambda path: export(uow(request), format, path, selection), suffix)
    media = {
        "ecsv": "text/plain",
        "votable": "application/x-votable+xml",
        "parquet": "application/vnd.apache.parquet",
    }
    return Response(
        content,
        media_type=media.get(format, "application/octet-stream"),
        headers={"Content-Disposition": f'attachment; filename="polstd_catalog{suffix}"'},
    )


@router.post(
    "/sets/{name}/plan", status_code=202, summary="Plan a set as a job (= polstd plan SET --band B --json)"
)
def plan(request: Request, name: str, body: PlanBody, user=Depends(writer)) -> dict[str, Any]:
    """The job's ``result`` is the command's JSON; with ``goal_pp`` or ``time_budget_h`` it has the ``time``
    object (each visit's exposure, the total, the pp-versus-time curve)."""
    from polstd.services.jobs import submit_plan

    payload = {"set_name": name, **body.model_dump(exclude_none=True)}
    return {"job": submit_plan(uow(request), payload, user.name, _limits(request))}


@router.post("/suggest", status_code=202, summary="Rank triplets as a job (= polstd set suggest --json)")
def suggest(request: Request, body: SuggestBody, user=Depends(writer)) -> dict[str, Any]:
    """The job's ``result`` is the command's JSON (the pool capped at the server's ``--max-triplets``).
    Saving a suggestion as a set is ``POST /sets``."""
    from polstd.services.jobs import submit_suggestion

    payload = body.model_dump(exclude_none=True)
    return {"job": submit_suggestion(uow(request), payload, user.name, _limits(request))}
