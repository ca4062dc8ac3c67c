"""``/api/v1``: JSON, the same objects as the command line's ``--json`` (the same use cases make them)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Query, Request, Response

from polstd.web.auth import admin, current_user, reader, uow, writer

router = APIRouter(dependencies=[Depends(reader)])


@router.get("/stars", summary="Search the catalog")
def stars(
    request: Request,
    search: str | None = None,
    selection: str | None = None,
    cls: Annotated[str | None, Query(alias="class")] = None,
    sample: str | None = None,
    band: str = "1",
    sort: str = "name",
    limit: int = 50,
    offset: int = 0,
) -> dict[str, Any]:
    """``{"total", "stars": [...]}``: search by any name, filter by saved selection, class (polarized, weak,
    intermediate in ``band``) and sample (faint, bright); ``sort`` by a column (``-`` first: descending)."""
    from polstd.services.star_listing import list_stars

    return list_stars(
        uow(request),
        search=search,
        selection=selection,
        cls=cls,
        sample=sample,
        band=band,
        sort=sort,
        limit=limit,
        offset=offset,
    )


@router.get("/stars/{name}", summary="One star (= polstd star NAME --json)")
def star(request: Request, name: str) -> dict[str, Any]:
    from polstd.services.star_details import star_details

    return star_details(uow(request), name)


@router.get("/sets", summary="The calibrator sets (= polstd sets --json)")
def sets(request: Request, values: str | None = None) -> list[dict[str, Any]]:
    from polstd.services.set_values import summarize_sets

    return [s.to_dict() for s in summarize_sets(uow(request), values)]


@router.get("/sets/{name}", summary="One calibrator set (its entry of polstd sets --json)")
def one_set(request: Request, name: str, values: str | None = None) -> dict[str, Any]:
    from polstd.services.set_management import show_set

    return show_set(uow(request), name, values).to_dict()


@router.post("/sets", status_code=201, summary="Create a set (= polstd set create)")
def create_set(
    request: Request,
    body: Annotated[
        dict[str, Any],
        Body(
            examples=[
                {"name": "mine", "scenario": "fpm", "band": 1, "weak": "HD 1", "polarized": ["HD 2", "HD 3"]}
            ]
        ),
    ],
    user=Depends(writer),
) -> dict[str, Any]:
    """``{"name", "scenario", "band", "weak", "polarized": [two names], "description"?, "force"?}``."""
    from polstd.services.set_management import create_set_from

    return create_set_from(uow(request), body, by=user.name)


@router.delete("/sets/{name}", status_code=204, summary="Delete a set (admin)")
def delete_set(request: Request, name: str, user=Depends(admin)) -> Response:
    from polstd.services.set_management import delete_set

    delete_set(uow(request), name, by=user.name)
    return Response(status_code=204)


@router.post("/budgets", status_code=202, summary="Run a budget as a job")
def submit_budget(
    request: Request,
    body: Annotated[
        dict[str, Any], Body(examples=[{"set": "fpm", "band": 1, "realizations": 20000, "seed": 7}])
    ],
) -> dict[str, Any]:
    """The body: ``set``, ``band``, ``realizations``, ``seed`` and any option by its name in the budget JSON's
    ``config``; ``"save": true`` stores the run (an account is needed for that).  → ``{"job": ID}``; the
    finished job's ``result`` is ``polstd budget ... --json`` for the same inputs."""
    from polstd.services.accounts import require
    from polstd.services.jobs import submit_budget as submit

    user = current_user(request)
    if isinstance(body, dict) and body.get("save"):
        require(user, "write")
    return {"job": submit(uow(request), body, None if user is None else user.name)}


@router.get("/budgets", summary="Saved budget runs (= polstd budget list --json)")
def budgets(request: Request) -> list[dict[str, Any]]:
    from polstd.services.budget_runs import list_saved_runs

    return [r.to_dict() for r in list_saved_runs(uow(request))]


@router.get("/budgets/{run_id}", summary="A saved budget run (= polstd budget show ID --json)")
def budget(request: Request, run_id: int) -> dict[str, Any]:
    from polstd.services.budget_runs import saved_run_report

    return saved_run_report(uow(request), run_id)


@router.get("/jobs", summary="Jobs, newest first (?mine=true: the caller's)")
def jobs(request: Request, mine: bool = False) -> list[dict[str, Any]]:
    from polstd.services.jobs import list_jobs

    user = current_user(request)
    if mine and user is None:
        return []
    return list_jobs(uow(request), user.name if mine and user is not None else None)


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
