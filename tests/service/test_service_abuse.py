"""The service under abuse: no anonymous work, every request bounded and validated when it is submitted
(422 naming the field, nothing queued), paged job listings without results, CSRF on cookie-authenticated API
writes, an atomic login limiter, 413 for a chunked body over the limit, stars whose names contain "/", and
job errors that name the uploaded files."""

from __future__ import annotations

import json
import threading

import pytest
from fastapi.testclient import TestClient
from test_service_api import _page_csrf, _service, bearer, wait_for

from polstd.db import UnitOfWork, make_engine
from polstd.errors import InputError
from polstd.services.accounts import add_user, create_token
from polstd.web import ServiceSettings, create_app
from polstd.web.auth import LoginLimiter


@pytest.fixture
def service(ready_url, monkeypatch):
    yield from _service(ready_url, monkeypatch)


@pytest.fixture
def queued_only(ready_sqlite_url):
    """A service that queues jobs but runs none (another server would), at most two per user."""
    engine = make_engine(ready_sqlite_url)
    add_user(UnitOfWork(engine), "olga", "observer")
    token = create_token(UnitOfWork(engine), "olga")[1]
    engine.dispose()
    settings = ServiceSettings(url=ready_sqlite_url, run_jobs=False, max_queued_jobs=2, max_realizations=5000)
    with TestClient(create_app(settings), base_url="http://127.0.0.1") as client:
        yield client, bearer(token)


BUDGET = {"set": "fpm", "band": 1, "realizations": 1000}


@pytest.mark.parametrize(
    "change, field, words",
    [
        ({"realizations": 2_000_000_000}, "realizations", "less than or equal to 100000000"),
        ({"realizations": 2_000_000}, "realizations", "at most 1,000,000 realizations"),
        ({"realizations": 0}, "realizations", "greater than or equal to 1"),
        ({"realizations": 10**23}, "realizations", "less than or equal to"),
        ({"realizations": "3000"}, "realizations", "valid integer"),
        ({"target_pa_deg": [float(k) for k in range(9000)]}, "target_pa_deg", "at most 1000 items"),
        ({"target_pa_deg": [float(k) for k in range(37)]}, "target_pa_deg", "at most 36 target points"),
        ({"target_pa_deg": "abc"}, "target_pa_deg", "not a number"),
        ({"band": 2}, "values", "no published value in Band 2"),
        ({"band": 7}, "band", "unknown CGI band 7"),
        ({"set": "nope"}, "set", "unknown calibrator set"),
        ({"flat": 2}, "flat", "Extra inputs are not permitted"),
        ({"seed": -1}, "seed", "greater than or equal to 0"),
    ],
)
def test_a_budget_request_is_validated_when_submitted(service, change, field, words):
    client, _, tokens = service
    olga = bearer(tokens["olga"])
    answer = client.post("/api/v1/budgets", json={**BUDGET, **change}, headers=olga)
    assert answer.status_code == 422, answer.text
    assert answer.json()["field"] == field and words in answer.json()["error"], answer.json()
    assert client.get("/api/v1/jobs", headers=olga).json()["total"] == 0  # nothing was queued


def test_a_nan_target_pa_is_refused(service):
    client, _, tokens = service
    body = json.dumps({**BUDGET, "target_pa_deg": float("nan")})  # the text NaN, which no JSON allows
    answer = client.post(
        "/api/v1/budgets",
        content=body,
        headers={**bearer(tokens["olga"]), "Content-Type": "application/json"},
    )
    assert answer.status_code == 422 and answer.json()["field"].startswith("target_pa_deg")


def test_anonymous_work_is_refused(service):
    client, _, _ = service
    assert client.post("/api/v1/budgets", json=BUDGET).status_code == 401
    suggest = client.post("/api/v1/suggest", json={"scenario": "fpm", "band": 1})
    assert suggest.status_code == 401


def test_the_servers_limits_and_the_per_user_queue(queued_only):
    client, olga = queued_only
    too_many = client.post("/api/v1/budgets", json={**BUDGET, "realizations": 5001}, headers=olga)
    assert too_many.status_code == 422 and "at most 5,000 realizations" in too_many.json()["error"]
    first, second = (client.post("/api/v1/budgets", json=BUDGET, headers=olga) for _ in range(2))
    assert first.status_code == second.status_code == 202
    third = client.post("/api/v1/budgets", json=BUDGET, headers=olga)
    assert third.status_code == 422 and third.json()["field"] == "job"
    assert (
        "olga has 2 jobs queued or running" in third.json()["error"] and "--max-queued-jobs 2" in third.text
    )
    page = client.get("/api/v1/jobs", params={"limit": 1}, headers=olga).json()
    assert page["total"] == 2 and len(page["jobs"]) == 1 and "result" not in page["jobs"][0]
    assert page["jobs"][0]["id"] == second.json()["job"]  # newest first
    assert (
        client.get("/api/v1/jobs", params={"limit": 1, "offset": 1}).json()["jobs"][0]["id"]
        == (first.json()["job"])
    )
    assert client.get("/api/v1/jobs", params={"limit": 201}).status_code == 422
    for bad in ({"max_realizations": 0}, {"max_target_points": 10**6}, {"max_queued_jobs": 0}):
        with pytest.raises(InputError) as error:
            ServiceSettings(url="sqlite:///unused", **bad)
        assert error.value.field == next(iter(bad))


def test_a_grid_jobs_result_grows_linearly_with_its_targets(service):
    client, _, tokens = service
    sizes = []
    for count in (3, 30):
        body = {**BUDGET, "realizations": 200, "target_pa_deg": [6.0 * k for k in range(count)]}
        job = wait_for(
            client, client.post("/api/v1/budgets", json=body, headers=bearer(tokens["olga"])).json()["job"]
        )
        assert job["state"] == "done", job["error"]
        assert all("request" not in point["config"] for point in job["result"]["targets"])
        sizes.append(len(json.dumps(job["result"])))
    assert sizes[1] < 12 * sizes[0]  # ten times the targets: about ten times the size, not a hundred


def _signed_in(client) -> str:
    """Sign olga in through the login form; the session's CSRF token (as the pages carry it)."""
    csrf = _page_csrf(client, "/login")
    signed_in = client.post("/login", data={"name": "olga", "password": "observer-password", "csrf": csrf})
    assert signed_in.is_success
    return _page_csrf(client, "/sets/fpm")


def test_cookie_authenticated_api_writes_need_the_csrf_token(service, tmp_path):
    client, _, _ = service
    token = _signed_in(client)
    assert client.post("/api/v1/budgets", json=BUDGET).status_code == 403  # the cookie alone
    foreign = {"Origin": "http://evil.example", "X-CSRF-Token": token}
    assert client.post("/api/v1/budgets", json=BUDGET, headers=foreign).status_code == 403
    files = {"file": ("m.csv", b"star,ra,dec,filter,p,p_err,pa\nX,1,1,V,1,0.1,10\n", "text/csv")}
    upload = client.post(
        "/api/v1/ingest/measurements", files=files, headers={"Origin": "http://evil.example"}
    )
    assert upload.status_code == 403
    night = client.post(
        "/api/v1/nights", files={"files": files["file"]}, headers={"Origin": "http://evil.example"}
    )
    assert night.status_code == 403
    same_site = client.post("/api/v1/budgets", json=BUDGET, headers={"X-CSRF-Token": token})
    assert same_site.status_code == 202
    assert client.get("/api/v1/jobs").status_code == 200  # reads need no token


def test_the_login_limiter_counts_concurrent_attempts():
    limiter = LoginLimiter(attempts=5, window_s=300.0)
    start, allowed = threading.Barrier(30), []

    def attempt():
        start.wait()
        allowed.append(limiter.attempt(("127.0.0.1", "olga")) is not None)

    threads = [threading.Thread(target=attempt) for _ in range(30)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sum(allowed) == 5
    fresh = LoginLimiter(attempts=2, window_s=300.0)
    stamp = fresh.attempt(("h", "n"))
    fresh.succeeded(("h", "n"), stamp)  # a success is not a failure
    assert fresh.attempt(("h", "n")) is not None and fresh.attempt(("h", "n")) is not None
    assert fresh.attempt(("h", "n")) is None


def test_a_chunked_upload_over_the_limit_is_413(service):
    client, _, tokens = service

    def body():  # no Content-Length: sent chunked
        yield b'--b\r\nContent-Disposition: form-data; name="file"; filename="big.csv"\r\n\r\n'
        for _ in range(40):
            yield b"x" * 65536

    answer = client.post(
        "/api/v1/ingest/measurements",
        content=body(),
        headers={**bearer(tokens["olga"]), "Content-Type": "multipart/form-data; boundary=b"},
    )
    assert answer.status_code == 413 and "--max-upload-mb" in answer.json()["error"]


def test_a_star_whose_name_has_a_slash_is_reachable(service, tmp_path):
    client, cli, _ = service
    table = tmp_path / "slash.csv"
    table.write_text("star,ra,dec,filter,p,p_err,pa,pa_err,reference\nCl 1/2 star,10,10,V,1,0.1,10,2,t\n")
    assert cli("ingest", "measurements", str(table)).exit_code == 0
    assert client.get("/api/v1/stars/Cl%201%2F2%20star").json()["star"] == "Cl 1/2 star"
    page = client.get("/stars/Cl%201%2F2%20star")
    assert page.status_code == 200 and "Cl 1/2 star" in page.text
    assert client.get("/stars/Cl%201%2F2%20star/figure.svg").headers["content-type"].startswith("image/svg")
    assert client.get("/api/v1/stars/no%2Fsuch").status_code == 404


def test_a_night_jobs_error_names_the_uploaded_files(service, tmp_path):
    from honir_generator import glass_c_night

    client, cli, tokens = service
    night = glass_c_night(tmp_path)
    assert cli("ingest", "honir", str(night)).exit_code == 0
    other = glass_c_night(tmp_path, name="again.csv", day=1)
    other.write_text(other.read_text().replace("generated HONIR night", "the same night, other bytes"))
    files = {"files": ("again.csv", other.read_bytes(), "text/csv")}
    job = wait_for(
        client, client.post("/api/v1/nights", files=files, headers=bearer(tokens["olga"])).json()["job"]
    )
    assert job["state"] == "failed" and job["error"].startswith(
        "again.csv: night 2026-12-01 was ingested before"
    )
    assert "polstd-job-" not in job["error"]
    assert 'give the field "replace"' in job["error"] and "--replace" not in job["error"]  # the API's name


def test_the_budget_form_takes_what_the_cli_takes(service):
    client, _, _ = service
    token = _signed_in(client)
    for target, expected in (("abc", 422), ("30,60", 303), ("all", 303), ("nan", 422)):
        answer = client.post(
            "/sets/fpm/budget",
            data={"csrf": token, "band": "1", "realizations": "500", "target_pa": target},
            follow_redirects=False,
        )
        assert answer.status_code == expected, (target, answer.text[:300])
    client.cookies.clear()
    anonymous = client.post("/sets/fpm/budget", data={"csrf": _page_csrf(client, "/login"), "band": "1"})
    assert anonymous.status_code == 401


def test_a_set_body_is_a_documented_model(service):
    client, _, tokens = service
    olga = bearer(tokens["olga"])
    one = {"name": "x", "scenario": "fpm", "band": 1, "weak": "TYC 3963-164-1", "polarized": ["Glass C"]}
    answer = client.post("/api/v1/sets", json=one, headers=olga)
    assert answer.status_code == 422 and answer.json()["field"] == "polarized"
    schema = client.get("/api/openapi.json").json()["components"]["schemas"]
    for model in ("BudgetBody", "SuggestBody", "SetBody", "WatchBody"):
        fields = schema[model]["properties"]
        assert all(f.get("description") for f in fields.values()), model  # every field documented


def test_the_catalog_page_filters_by_class_as_the_api_does(service):
    client, _, _ = service
    page = client.get("/", params={"class": "weak"}).text
    api = client.get("/api/v1/stars", params={"class": "weak"}).json()
    listed = [s["name"] for s in api["stars"]]
    assert listed and all(name in page for name in listed)
    assert "Glass C" not in page  # polarized: filtered out, not ignored
    assert '<select name="class">' in page


def test_a_budget_job_page_shows_what_the_cli_shows(service):
    client, _, tokens = service
    olga = bearer(tokens["olga"])
    body = {"set": "nd", "band": 1, "realizations": 20000, "geometry": "common"}
    job = wait_for(client, client.post("/api/v1/budgets", json=body, headers=olga).json()["job"])
    page = client.get(f"/jobs/{job['id']}").text
    assert "Calibrator LPF: HD 175634" in page and "calibrator_lpf" not in page  # the table's labels
    assert "Median [16 %, 84 %]" in page and " ± " in page  # the Monte Carlo errors and the interval
    assert 'id="warnings"' in page and "has not converged" in page and "heavy-tailed" in page
    assert "geometry: one common nominal roll" in page and "quote the median" in page
    grid = {"set": "fpm", "band": 1, "realizations": 500, "target_pa_deg": "all"}
    grid_job = wait_for(client, client.post("/api/v1/budgets", json=grid, headers=olga).json()["job"])
    grid_page = client.get(f"/jobs/{grid_job['id']}").text
    assert 'id="grid-terms"' in grid_page and "Flat field" in grid_page


def test_the_api_docs_page_renders_code_and_lists_the_body_fields(service):
    client, _, _ = service
    page = client.get("/api/docs").text
    assert "``" not in page and "<code>" in page
    assert "<code>realizations</code>" in page and "N per run" in page  # BudgetBody's field and description
    star = client.get("/stars/Glass%20C").text
    assert 'id="visibility-computing"' in star and "Computing the visibility" in star


def test_query_lists_and_pages_are_bounded(service):
    client, _, _ = service
    assert client.get("/api/v1/stars", params={"limit": 10**9}).status_code == 422
    assert client.get("/api/v1/stars", params={"offset": -1}).status_code == 422
    many = client.get("/api/v1/visibility", params=[("star", "Glass C")] * 501)
    assert many.status_code == 422 and many.json()["field"] == "star"
    assert client.get("/api/v1/visibility", params=[("star", "Glass C")]).status_code == 200
