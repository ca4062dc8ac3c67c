"""The web pages: server-rendered HTML (usable without JavaScript; the job page polls its progress)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import quote, urlencode

from fastapi import APIRouter, Depends, File, Form, Query, Request, UploadFile
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates

from polstd.errors import InputError, PolstdError
from polstd.web.auth import (
    SESSION_COOKIE,
    admin,
    catalog_snapshot,
    check_csrf,
    csrf_token,
    current_user,
    design_factory,
    reader,
    uow,
    uploaded,
    writer,
)

#: The pages' Jinja templates (beside this module).
TEMPLATES = Path(__file__).parent / "templates"

router = APIRouter()
PAGE_SIZE = 50


def _templates(request: Request) -> Jinja2Templates:
    app = request.app
    if not hasattr(app.state, "templates"):
        from polstd.budget.calibrator_values import cited_origin
        from polstd.budget.report import budget_headline, geometry_line, term_label
        from polstd.formatting import format_pp

        templates = Jinja2Templates(directory=TEMPLATES)
        templates.env.filters["pp"] = format_pp
        templates.env.filters["urlname"] = lambda name: quote(str(name), safe="")
        templates.env.filters["cited_origin"] = cited_origin
        templates.env.filters["term_label"] = term_label  # the CLI's labels, from one home
        templates.env.filters["inline_code"] = inline_code
        templates.env.filters["budget_headline"] = budget_headline
        templates.env.filters["geometry_line"] = geometry_line
        app.state.templates = templates
    return app.state.templates


def inline_code(text: str | None):
    """A docstring's reST ``code`` as HTML <code> (the rest escaped): the API docs page showed the backticks."""
    from markupsafe import Markup, escape

    parts = str(text or "").split("``")
    return Markup(
        "".join(f"<code>{escape(p)}</code>" if i % 2 else str(escape(p)) for i, p in enumerate(parts))
    )


def request_fields(schema: dict[str, Any], operation: dict[str, Any]) -> list[dict[str, Any]]:
    """The fields of an operation's JSON body (its pydantic model in the schema's components), each with its
    type and description, for the API docs page."""
    content = (operation.get("requestBody") or {}).get("content", {}).get("application/json", {})
    ref = (content.get("schema") or {}).get("$ref", "")
    model = schema.get("components", {}).get("schemas", {}).get(ref.rsplit("/", 1)[-1], {})
    required = set(model.get("required", ()))
    return [
        {
            "name": name,
            "type": field.get("type")
            or " | ".join(str(a.get("type", a.get("const", "…"))) for a in field.get("anyOf", [])),
            "required": name in required,
            "description": field.get("description", ""),
        }
        for name, field in model.get("properties", {}).items()
    ]


def render(request: Request, template: str, context: dict[str, Any], status_code: int = 200) -> HTMLResponse:
    base = {"user": current_user(request), "csrf": csrf_token(request)}
    return _templates(request).TemplateResponse(
        request, template, {**base, **context}, status_code=status_code
    )


def error_page(request: Request, status: int, message: str) -> HTMLResponse:
    try:
        return render(request, "error.html", {"status": status, "message": message}, status_code=status)
    except PolstdError:  # the caller's credentials are the problem: a page without them
        request.state.user, request.state.web_session = None, None
        return render(request, "error.html", {"status": status, "message": message}, status_code=status)


def _svg(figure) -> Response:
    buffer = io.StringIO()
    figure.savefig(buffer, format="svg", bbox_inches="tight")
    return Response(buffer.getvalue(), media_type="image/svg+xml")


@router.get("/", response_class=HTMLResponse, dependencies=[Depends(reader)])
def catalog_page(
    request: Request,
    search: str = "",
    selection: str = "",
    cls: Annotated[str, Query(alias="class")] = "",  # the API's name for the filter
    sample: str = "",
    band: str = "1",
    sort: str = "name",
    page: int = 1,
):
    from polstd.services.star_listing import CLASSES, SAMPLES, list_stars

    page = max(page, 1)
    listing = list_stars(
        uow(request),
        snapshot=catalog_snapshot(request),
        search=search or None,
        selection=selection or None,
        cls=cls or None,
        sample=sample or None,
        band=band,
        sort=sort,
        limit=PAGE_SIZE,
        offset=(page - 1) * PAGE_SIZE,
    )
    query = {"search": search, "selection": selection, "class": cls, "sample": sample, "band": band}

    def link(**changes) -> str:
        return "/?" + urlencode({**query, "sort": sort, "page": page, **changes})

    pages = max(1, -(-listing["total"] // PAGE_SIZE))
    return render(
        request,
        "catalog.html",
        {
            "listing": listing,
            "query": query,
            "sort": sort,
            "page": page,
            "pages": pages,
            "link": link,
            "classes": CLASSES,
            "samples": SAMPLES,
        },
    )


@router.get("/sky.svg", dependencies=[Depends(reader)])
def sky_map(request: Request, frame: str = "icrs", band: str = "1"):
    from polstd.plots import candidates_sky_figure

    return _svg(candidates_sky_figure(catalog_snapshot(request).stars(band), frame=frame))


def observed_nights(details: dict[str, Any]) -> list[str]:
    """The dates of the ingested HONIR nights that measured the star, newest first (``details``: its
    ``polstd star --json``, whose measurements name their nights)."""
    return sorted({m["night"] for m in details["measurements"] if m["night"] is not None}, reverse=True)


@router.get("/stars/{name:path}/figure.svg", dependencies=[Depends(reader)])
def star_figure(request: Request, name: str):
    from polstd.plots import serkowski_figure
    from polstd.services.star_details import star_details

    return _svg(serkowski_figure(star_details(uow(request), name, factory=design_factory(request))))


@router.get("/stars/{name:path}/visibility.svg", dependencies=[Depends(reader)])
def star_visibility(request: Request, name: str, observatory: str = "roman"):
    """Roman's windows (or HONIR's hours per night, with the nights that observed it) over the CGI period."""
    from polstd import Catalog
    from polstd.services.star_details import star_details

    page_uow = uow(request)
    with page_uow:
        details = star_details(page_uow, name, factory=design_factory(request))
        observed = observed_nights(details) if observatory == "honir" else []
    with Catalog.sharing(request.app.state.engine) as catalog:
        result = catalog.visibility([details["star"]], observatory)
        return _svg(result.plot(observed_nights=observed))


# After the figures' routes: a star's name may contain "/" (every stored star has a page), so the page's route
# takes the rest of the path, and would take theirs too if it came first.
@router.get("/stars/{name:path}", response_class=HTMLResponse, dependencies=[Depends(reader)])
def star_page(request: Request, name: str):
    from polstd.services.set_management import sets_containing
    from polstd.services.star_details import star_details

    page_uow = uow(request)
    with page_uow:  # one transaction (one connection) for the whole page
        details = star_details(page_uow, name, factory=design_factory(request))
        member_of = sets_containing(page_uow, details["star"])
    nights = observed_nights(details)
    return render(request, "star.html", {"star": details, "member_of": member_of, "nights": nights})


@router.get("/sets", response_class=HTMLResponse, dependencies=[Depends(reader)])
def sets_page(request: Request, left: str = "", right: str = ""):
    from polstd.services.set_values import summarize_sets

    summaries = summarize_sets(uow(request))
    by_name = {s.name: s for s in summaries}
    compared = [by_name[n] for n in (left, right) if n in by_name]
    return render(
        request, "sets.html", {"sets": summaries, "compared": compared, "left": left, "right": right}
    )


@router.get("/sets/{name}", response_class=HTMLResponse, dependencies=[Depends(reader)])
def set_page(
    request: Request, name: str, created: bool = False, warning: Annotated[list[str] | None, Query()] = None
):
    from polstd.services.budget_listing import list_saved_runs
    from polstd.services.exposure_runs import set_exposures
    from polstd.services.set_management import show_set

    summary = show_set(uow(request), name)
    runs = list_saved_runs(uow(request), summary.name)
    exposures = set_exposures(uow(request), summary)
    context = {
        "set": summary,
        "runs": runs,
        "exposures": exposures,
        "created": created,
        "warnings": warning or [],
    }
    return render(request, "set.html", context)


@router.get("/sets/{name}/followup", response_class=HTMLResponse, dependencies=[Depends(reader)])
def followup_page(
    request: Request,
    name: str,
    band: Annotated[int, Query(ge=1, le=4)] = 1,
    goal_pp: Annotated[float | None, Query(gt=0, le=100)] = None,
):
    """What to observe next with HONIR (``polstd plan followup``, 5,000 realizations per budget)."""
    from polstd.services.followup import FollowupRequest, followup

    data = followup(
        uow(request), FollowupRequest(set_name=name, band=band, goal_pp=goal_pp, realizations=5_000)
    )
    return render(request, "followup.html", {"f": data})


@router.post("/sets/{name}/budget", dependencies=[Depends(reader)])
def run_budget_form(
    request: Request,
    name: str,
    csrf: Annotated[str, Form()] = "",
    band: Annotated[str, Form()] = "1",
    realizations: Annotated[int, Form()] = 20_000,
    seed: Annotated[int, Form()] = 2026,
    target_pa: Annotated[str, Form()] = "30",
    save: Annotated[bool, Form()] = False,
):
    from polstd.services.jobs import submit_budget

    check_csrf(request, csrf)
    user = writer(request)
    body = {
        "set": name,
        "band": band,
        "realizations": realizations,
        "seed": seed,
        "save": save,
        "target_pa_deg": target_pa.strip(),  # what the CLI's --target-pa takes: A, A,B,... or all
    }
    job_id = submit_budget(uow(request), body, user.name, request.app.state.settings.limits)
    return RedirectResponse(f"/jobs/{job_id}", status_code=303)


@router.post("/sets/{name}/plan", dependencies=[Depends(reader)])
def run_plan_form(
    request: Request,
    name: str,
    csrf: Annotated[str, Form()] = "",
    band: Annotated[str, Form()] = "1",
    goal_pp: Annotated[str, Form()] = "",
    time_budget_h: Annotated[str, Form()] = "",
):
    """Queue ``polstd plan SET --band B [--goal-pp X | --time-budget-h H]`` from the set page."""
    from polstd.services.jobs import submit_plan

    check_csrf(request, csrf)
    user = writer(request)
    body: dict[str, Any] = {"set_name": name, "band": band}
    for key, text in (("goal_pp", goal_pp), ("time_budget_h", time_budget_h)):
        if text.strip():
            try:
                body[key] = float(text)
            except ValueError:
                raise InputError(f"expected a number, got {text!r}", field=key) from None
    job_id = submit_plan(uow(request), body, user.name, request.app.state.settings.limits)
    return RedirectResponse(f"/jobs/{job_id}", status_code=303)


@router.get("/jobs", response_class=HTMLResponse, dependencies=[Depends(reader)])
def jobs_page(request: Request):
    from polstd.services.jobs import list_jobs

    user = current_user(request)
    everybody = list_jobs(uow(request), limit=100)["jobs"]
    mine = [j for j in everybody if user is not None and j["owner"] == user.name]
    return render(request, "jobs.html", {"mine": mine, "everybody": everybody})


@router.get("/jobs/{job_id}", response_class=HTMLResponse, dependencies=[Depends(reader)])
def job_page(request: Request, job_id: int):
    from polstd.services.jobs import get_job

    return render(request, "job.html", {"job": get_job(uow(request), job_id)})


@router.get("/jobs/{job_id}/figure.svg", dependencies=[Depends(reader)])
def job_figure(request: Request, job_id: int):
    from polstd.errors import NotFoundError
    from polstd.plots import budget_figure, budget_grid_figure
    from polstd.services.jobs import get_job

    job = get_job(uow(request), job_id)
    result = job["result"]
    if result is None:
        raise NotFoundError(f"job {job_id} has no result yet")
    if job["kind"] != "budget":
        raise NotFoundError(f"job {job_id} is a {job['kind']} job: only budget jobs have a figure")
    return _svg(budget_grid_figure(result) if "targets" in result else budget_figure(result))


@router.get("/login", response_class=HTMLResponse)
def login_page(request: Request, error: str = ""):
    return render(request, "login.html", {"error": error})


@router.post("/login")
def login_form(
    request: Request,
    name: Annotated[str, Form()],
    password: Annotated[str, Form()],
    csrf: Annotated[str, Form()] = "",
):
    from polstd.services.accounts import SESSION_HOURS, login

    check_csrf(request, csrf)
    limiter = request.app.state.limiter
    key = (request.client.host if request.client else "?", name)
    stamp = limiter.attempt(key)
    if stamp is None:
        return render(request, "login.html", {"error": "too many failed attempts: wait a few minutes"}, 429)
    signed_in = login(uow(request), name, password)
    if signed_in is None:
        return render(request, "login.html", {"error": "wrong name or password"}, 401)
    limiter.succeeded(key, stamp)
    response = RedirectResponse("/", status_code=303)
    response.set_cookie(
        SESSION_COOKIE,
        signed_in[0],
        max_age=SESSION_HOURS * 3600,
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
    )
    return response


@router.post("/logout")
def logout_form(request: Request, csrf: Annotated[str, Form()] = ""):
    from polstd.services.accounts import logout

    check_csrf(request, csrf)
    if cookie := request.cookies.get(SESSION_COOKIE):
        logout(uow(request), cookie)
    response = RedirectResponse("/", status_code=303)
    response.delete_cookie(SESSION_COOKIE)
    return response


@router.get("/admin/audit", response_class=HTMLResponse)
def audit_page(request: Request):
    from polstd.services.accounts import audit_log

    admin(request)
    return render(request, "audit.html", {"entries": audit_log(uow(request))})


@router.get("/nights", response_class=HTMLResponse, dependencies=[Depends(reader)])
def nights_page(request: Request):
    from polstd.services.night_listing import list_nights

    return render(request, "nights.html", {"nights": list_nights(uow(request))})


@router.get("/nights/{night}", response_class=HTMLResponse, dependencies=[Depends(reader)])
def night_page(request: Request, night: str):
    from polstd.services.night_listing import night_details

    return render(request, "night.html", {"night": night_details(uow(request), night)})


@router.post("/nights/upload")
def upload_night_form(
    request: Request,
    files: Annotated[list[UploadFile], File()],
    csrf: Annotated[str, Form()] = "",
    replace: Annotated[bool, Form()] = False,
    create_unknown: Annotated[bool, Form()] = False,
    constants: Annotated[str, Form()] = "",
):
    from polstd.services.jobs import submit_night

    check_csrf(request, csrf)
    user = writer(request)
    job_id = submit_night(
        uow(request),
        uploaded(files),
        owner=user.name,
        replace=replace,
        create_unknown=create_unknown,
        constants=constants or None,
    )
    return RedirectResponse(f"/jobs/{job_id}", status_code=303)


@router.post("/sets/{name}/watch")
def watch_form(
    request: Request, name: str, csrf: Annotated[str, Form()] = "", watched: Annotated[bool, Form()] = False
):
    from polstd.services.watched_sets import watch_set

    check_csrf(request, csrf)
    user = writer(request)
    watch_set(uow(request), name, watched, by=user.name)
    return RedirectResponse(f"/sets/{quote(name, safe='')}", status_code=303)


@router.post("/sets/create")
def create_set_form(
    request: Request,
    csrf: Annotated[str, Form()] = "",
    name: Annotated[str, Form()] = "",
    scenario: Annotated[str, Form()] = "fpm",
    band: Annotated[str, Form()] = "1",
    weak: Annotated[str, Form()] = "",
    polarized_1: Annotated[str, Form()] = "",
    polarized_2: Annotated[str, Form()] = "",
    description: Annotated[str, Form()] = "",
    force: Annotated[bool, Form()] = False,
):
    """``polstd set create`` from the sets page (an observer or an admin); its warnings on the new set's page."""
    from polstd.services.set_management import create_set_from

    check_csrf(request, csrf)
    user = writer(request)
    body = {
        "name": name,
        "scenario": scenario,
        "band": band,
        "weak": weak,
        "polarized": [polarized_1, polarized_2],
        "description": description or None,
        "force": force,
    }
    created = create_set_from(uow(request), body, by=user.name)
    warnings = "".join(f"&warning={quote(w, safe='')}" for w in created["warnings"])
    return RedirectResponse(f"/sets/{quote(created['name'], safe='')}?created=1{warnings}", status_code=303)


@router.post("/sets/{name}/delete")
def delete_set_form(request: Request, name: str, csrf: Annotated[str, Form()] = ""):
    """Delete a user set (an admin, as ``DELETE /api/v1/sets/NAME``)."""
    from polstd.services.set_management import delete_set

    check_csrf(request, csrf)
    user = admin(request)
    delete_set(uow(request), name, by=user.name)
    return RedirectResponse("/sets", status_code=303)


@router.get("/ingest", response_class=HTMLResponse, dependencies=[Depends(reader)])
def ingest_page(request: Request):
    return render(request, "ingest.html", {})


@router.post("/ingest/measurements")
def upload_measurements_form(
    request: Request,
    file: Annotated[UploadFile, File()],
    csrf: Annotated[str, Form()] = "",
    source: Annotated[str, Form()] = "",
    reference: Annotated[str, Form()] = "",
    p_unit: Annotated[str, Form()] = "",
):
    from polstd.services.jobs import submit_measurements

    check_csrf(request, csrf)
    user = writer(request)
    job_id = submit_measurements(
        uow(request),
        uploaded([file]),
        owner=user.name,
        source=source or None,
        reference=reference or None,
        p_unit=p_unit or None,
    )
    return RedirectResponse(f"/jobs/{job_id}", status_code=303)
