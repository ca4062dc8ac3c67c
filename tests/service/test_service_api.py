"""The HTTP API in process (httpx against the ASGI app, its job thread running), on SQLite and PostgreSQL:
the same objects as the CLI's --json, accounts and roles, CSRF, limits, jobs."""

from __future__ import annotations

import json
import os
import sys
import threading
import time

import pytest
from fastapi.testclient import TestClient
from helpers import cli_on, set_create_args
from honir_generator import glass_c_night

from polstd.db import UnitOfWork, make_engine
from polstd.errors import InputError
from polstd.services.accounts import add_user, create_token
from polstd.services.job_execution import execute_job_at
from polstd.services.jobs import get_job, submit_budget
from polstd.web import ServiceSettings, create_app


@pytest.fixture
def service(ready_url, monkeypatch):
    """``(client, cli, tokens)``: the service on a ready catalog (jobs in its own thread), the CLI on the same
    database, and bearer tokens of an observer and an admin; on SQLite and PostgreSQL."""
    yield from _service(ready_url, monkeypatch)


@pytest.fixture
def http_service(ready_sqlite_url, monkeypatch):
    """The same on SQLite only, for what the HTTP layer does whatever the backend (forms, limits, files,
    figures, exports)."""
    yield from _service(ready_sqlite_url, monkeypatch)


def _service(ready_url, monkeypatch):
    engine = make_engine(ready_url)
    uow = UnitOfWork(engine)
    add_user(uow, "olga", "observer", "observer-password")
    add_user(uow, "ada", "admin")  # tokens only (a password costs a 16 MiB scrypt)
    tokens = {name: create_token(uow, name)[1] for name in ("olga", "ada")}
    engine.dispose()
    app = create_app(ServiceSettings(url=ready_url, workers=0, job_poll_s=0.05, max_upload_mb=1.0))
    with TestClient(app, base_url="http://127.0.0.1") as client:
        yield client, cli_on(ready_url, monkeypatch), tokens


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def wait_for(client, job_id: int, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"/api/v1/jobs/{job_id}").json()
        if job["state"] in ("done", "failed", "cancelled"):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not finish: {job}")


def test_health_schema_and_docs_page_need_no_internet(http_service):
    client, _, _ = http_service
    health = client.get("/healthz").json()
    assert health["ok"] and health["database"]["current"] and health["jobs"]["running"]
    schema = client.get("/api/openapi.json").json()
    assert "/api/v1/stars" in schema["paths"] and "/api/v1/budgets" in schema["paths"]
    docs = client.get("/api/docs").text
    assert "GET /api/v1/stars/{name}" in docs
    for page in ("/", "/api/docs", "/sets", "/stars/Glass%20C", "/login"):
        html = client.get(page).text
        assert "https://" not in html and "http://" not in html.replace('"http://www.w3.org', ""), page


def test_every_request_is_one_json_line_of_the_access_log(http_service, caplog):
    client, _, tokens = http_service
    with caplog.at_level("INFO", logger="polstd.web.access"):
        watch = client.post("/api/v1/sets/fpm/watch", json={"watched": False}, headers=bearer(tokens["olga"]))
        assert watch.status_code == 200
        assert client.get("/api/v1/stars/No%20Such%20Star").status_code == 404
    lines = [json.loads(r.getMessage()) for r in caplog.records if r.name == "polstd.web.access"]
    assert [(x["method"], x["path"], x["status"], x["user"]) for x in lines] == [
        ("POST", "/api/v1/sets/fpm/watch", 200, "olga"),  # the account, when the request used one
        ("GET", "/api/v1/stars/No Such Star", 404, None),
    ]
    assert all(x["ms"] >= 0 and x["client"] for x in lines)


def test_stars_and_sets_are_the_cli_objects(service):
    client, cli, _ = service
    star = client.get("/api/v1/stars/hd175634")
    assert star.status_code == 200
    assert star.json() == json.loads(cli("star", "HD 175634", "--json").stdout)
    assert client.get("/api/v1/sets").json() == json.loads(cli("sets", "--json").stdout)
    assert client.get("/api/v1/sets/FPM").json()["set"] == "fpm"
    for observatory in ("roman", "honir"):
        figure = client.get("/stars/Glass%20C/visibility.svg", params={"observatory": observatory})
        assert figure.status_code == 200 and figure.text.lstrip().startswith("<?xml")
        assert "observed (HONIR nights)" not in figure.text  # no night ingested yet: no strip
    missing = client.get("/api/v1/stars/No%20Such%20Star")
    assert missing.status_code == 404 and "No Such Star" in missing.json()["error"]


def test_catalog_search_filters_sorting_and_sql_metacharacters(http_service):
    client, _, _ = http_service
    everything = client.get("/api/v1/stars", params={"limit": 500}).json()
    assert everything["total"] == len(everything["stars"]) >= 6
    found = client.get("/api/v1/stars", params={"search": "HD175634"}).json()
    assert [s["name"] for s in found["stars"]] == ["HD 175634"]
    polarized = client.get("/api/v1/stars", params={"class": "polarized", "sort": "-p_pct"}).json()["stars"]
    assert polarized and all(s["p_pct"] >= 2.0 for s in polarized)
    assert [s["p_pct"] for s in polarized] == sorted((s["p_pct"] for s in polarized), reverse=True)
    for crafted in ("'; DROP TABLE stars; --", "%", "_", "\\", '" OR 1=1 --'):
        answer = client.get("/api/v1/stars", params={"search": crafted})
        assert answer.status_code == 200 and answer.json()["total"] == 0, crafted
    assert client.get("/api/v1/stars", params={"limit": 500}).json()["total"] == everything["total"]
    bad = client.get("/api/v1/stars", params={"sort": "color"})
    assert bad.status_code == 422 and bad.json()["field"] == "sort"


def test_only_a_server_process_hands_the_interpreter_lock_round_faster(ready_sqlite_url):
    from polstd.web.app import SERVER_SWITCH_INTERVAL_S, configure_server_process

    before = sys.getswitchinterval()
    try:
        create_app(ServiceSettings(url=ready_sqlite_url, run_jobs=False))
        assert sys.getswitchinterval() == before  # a library user's process is left as it is
        configure_server_process()  # what polstd serve (and each of its --processes) calls
        assert sys.getswitchinterval() == pytest.approx(SERVER_SWITCH_INTERVAL_S)
    finally:
        sys.setswitchinterval(before)


def test_concurrent_pages_reuse_the_pools_connections(ready_url):
    """A server process works on ``request_threads`` requests at once and its pool keeps a connection open
    for each: under a burst of concurrent pages no connection is opened per page (on PostgreSQL that started
    a server process and lost the prepared statements, for a quarter of the pages under load)."""
    from concurrent.futures import ThreadPoolExecutor

    import anyio.to_thread
    from sqlalchemy import event

    from polstd.web.settings import SERVICE_CONNECTIONS

    settings = ServiceSettings(url=ready_url, workers=0, request_threads=4)
    app = create_app(settings)
    engine = app.state.engine
    assert engine.pool.size() == 4 + SERVICE_CONNECTIONS
    opened = []
    event.listen(engine, "connect", lambda *_: opened.append(threading.get_ident()))
    with TestClient(app, base_url="http://127.0.0.1") as client:
        limit = client.portal.call(lambda: anyio.to_thread.current_default_thread_limiter().total_tokens)
        assert limit == 4
        with ThreadPoolExecutor(12) as pool:
            statuses = list(pool.map(lambda k: client.get("/stars/Glass%20C").status_code, range(60)))
    assert statuses == [200] * 60
    assert len(opened) <= 4 + SERVICE_CONNECTIONS
    with pytest.raises(InputError) as error:
        ServiceSettings(url="sqlite:///unused", request_threads=0)
    assert error.value.field == "request_threads"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a thread's niceness: Linux")
def test_the_job_thread_runs_below_the_pages(http_service):
    client, _, _ = http_service
    assert client.get("/healthz").json()["jobs"]["running"]
    job_thread = client.app.state.worker.thread.native_id
    default = ServiceSettings(url="sqlite:///unused").job_niceness
    assert os.getpriority(os.PRIO_PROCESS, job_thread) == max(default, os.getpriority(os.PRIO_PROCESS, 0))
    with pytest.raises(InputError) as error:
        ServiceSettings(url="sqlite:///unused", job_niceness=20)
    assert error.value.field == "job_niceness"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a thread's niceness: Linux")
def test_a_job_on_a_worker_runs_at_the_niceness_it_is_given(ready_sqlite_url):
    engine = make_engine(ready_sqlite_url)
    job_id = submit_budget(UnitOfWork(engine), {"set": "fpm", "band": 1, "realizations": 500}, "olga")
    seen: dict = {}

    def worker_thread():
        execute_job_at(ready_sqlite_url, job_id, niceness=7)
        seen["niceness"] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    thread = threading.Thread(target=worker_thread)
    thread.start()
    thread.join()
    assert seen["niceness"] == max(7, os.getpriority(os.PRIO_PROCESS, 0))
    assert get_job(UnitOfWork(engine), job_id)["state"] == "done"
    engine.dispose()


def test_a_budget_job_gives_polstd_budget_json(service):
    client, cli, tokens = service
    olga = bearer(tokens["olga"])
    body = {"set": "fpm", "band": 1, "realizations": 3000, "seed": 7}
    assert client.post("/api/v1/budgets", json=body).status_code == 401  # no anonymous work
    submitted = client.post("/api/v1/budgets", json=body, headers=olga)
    assert submitted.status_code == 202
    job = wait_for(client, submitted.json()["job"])
    assert job["state"] == "done" and job["progress"] == 1.0 and job["owner"] == "olga"
    expected = json.loads(cli("budget", "fpm", "--band", "1", "-n", "3000", "--seed", "7", "--json").stdout)
    assert job["result"] == expected
    grid = client.post(
        "/api/v1/budgets",
        json={"set": "fpm", "band": 1, "realizations": 2000, "target_pa_deg": "all"},
        headers=olga,
    )
    assert wait_for(client, grid.json()["job"])["result"]["summary"]["worst_target_pa_deg"] is not None
    bad = client.post("/api/v1/budgets", json={"set": "fpm", "band": 1, "flat": 2}, headers=olga)
    assert bad.status_code == 422 and bad.json()["field"] == "flat"
    unknown = client.post("/api/v1/budgets", json={"set": "nope", "band": 1}, headers=olga)
    assert unknown.status_code == 422 and unknown.json()["field"] == "set"
    assert "unknown calibrator set" in unknown.json()["error"]


def test_saved_budgets_need_an_account_and_match_budget_show(service):
    client, cli, tokens = service
    body = {"set": "fpm", "band": 1, "realizations": 2000, "seed": 3, "save": True}
    assert client.post("/api/v1/budgets", json=body).status_code == 401
    job = wait_for(
        client, client.post("/api/v1/budgets", json=body, headers=bearer(tokens["olga"])).json()["job"]
    )
    run_id = job["result"]["id"]
    assert job["owner"] == "olga" and [r["id"] for r in client.get("/api/v1/budgets").json()] == [run_id]
    assert client.get(f"/api/v1/budgets/{run_id}").json() == json.loads(
        cli("budget", "show", str(run_id), "--json").stdout
    )


def test_writes_need_the_right_role_and_are_audited(service):
    client, cli, tokens = service
    new_set = {
        "name": "mine",
        "scenario": "fpm",
        "band": 1,
        "weak": "TYC 3963-164-1",
        "polarized": ["TYC 3152-569-1", "Glass C"],
    }
    assert client.post("/api/v1/sets", json=new_set).status_code == 401
    assert client.post("/api/v1/sets", json=new_set, headers=bearer("polstd_not-a-token")).status_code == 401
    assert client.post("/api/v1/sets", json=new_set, headers={"Authorization": "Basic x"}).status_code == 401
    created = client.post("/api/v1/sets", json=new_set, headers=bearer(tokens["olga"]))
    assert created.status_code == 201 and created.json()["name"] == "mine"
    assert client.delete("/api/v1/sets/mine", headers=bearer(tokens["olga"])).status_code == 403
    assert client.get("/api/v1/audit", headers=bearer(tokens["olga"])).status_code == 403
    assert client.delete("/api/v1/sets/mine", headers=bearer(tokens["ada"])).status_code == 204
    log = client.get("/api/v1/audit", headers=bearer(tokens["ada"])).json()
    assert [(e["user"], e["action"], e["object"]) for e in log[:2]] == [
        ("ada", "delete", "set mine"),
        ("olga", "create", "set mine"),
    ]
    assert cli("token", "revoke", "olga").exit_code == 0
    assert client.post("/api/v1/sets", json=new_set, headers=bearer(tokens["olga"])).status_code == 401


def test_jobs_can_be_cancelled_by_their_owner_or_an_admin(http_service):
    client, _, tokens = http_service
    body = {"set": "fpm", "band": 1, "realizations": 1_000_000, "seed": 1}
    job_id = client.post("/api/v1/budgets", json=body, headers=bearer(tokens["olga"])).json()["job"]
    assert client.delete(f"/api/v1/jobs/{job_id}").status_code == 401
    client.delete(f"/api/v1/jobs/{job_id}", headers=bearer(tokens["olga"]))
    job = wait_for(client, job_id)
    assert job["state"] == "cancelled" and job["result"] is None
    mine = client.get("/api/v1/jobs", params={"mine": True}, headers=bearer(tokens["olga"])).json()
    assert [j["id"] for j in mine["jobs"]] == [job_id] and mine["total"] == 1
    assert "result" not in mine["jobs"][0]  # a listing never carries results


def test_form_posts_need_their_csrf_token_and_logins_are_rate_limited(http_service):
    client, _, _ = http_service
    assert client.post("/sets/fpm/budget", data={"band": "1"}).status_code == 403
    login_page = client.get("/login")
    csrf = login_page.text.split('name="csrf" value="')[1].split('"')[0]
    assert client.post("/login", data={"name": "olga", "password": "x"}).status_code == 403  # no token
    wrong = client.post("/login", data={"name": "olga", "password": "wrong-password", "csrf": csrf})
    assert wrong.status_code == 401
    signed_in = client.post(
        "/login", data={"name": "olga", "password": "observer-password", "csrf": csrf}, follow_redirects=False
    )
    assert signed_in.status_code == 303
    cookie = signed_in.headers["set-cookie"]
    assert "polstd_session=" in cookie and "HttpOnly" in cookie and "SameSite=lax" in cookie
    session_csrf = _page_csrf(client, "/sets/fpm")
    ran = client.post(
        "/sets/fpm/budget",
        data={"csrf": session_csrf, "band": "1", "realizations": "1000"},
        follow_redirects=False,
    )
    assert ran.status_code == 303 and ran.headers["location"].startswith("/jobs/")
    assert wait_for(client, int(ran.headers["location"].split("/")[-1]))["owner"] == "olga"
    client.cookies.clear()
    csrf = _page_csrf(client, "/login")
    codes = [
        client.post("/login", data={"name": "nobody", "password": "nope-nope", "csrf": csrf}).status_code
        for _ in range(6)
    ]
    assert codes == [401] * 5 + [429]


def _page_csrf(client, path: str, **kwargs) -> str:
    return client.get(path, **kwargs).text.split('name="csrf" value="')[1].split('"')[0]


def test_sets_are_created_and_deleted_from_the_pages(service):
    client, cli, tokens = service
    members = {"weak": "TYC 3963-164-1", "polarized_1": "TYC 3152-569-1", "polarized_2": "Glass C"}
    anonymous = client.post(
        "/sets/create", data={"csrf": _page_csrf(client, "/sets"), "name": "x", **members}
    )
    assert anonymous.status_code == 401 and "sign in" in anonymous.text.lower()
    assert 'id="create-set"' in client.get("/sets").text and "disabled" in client.get("/sets").text
    csrf = _page_csrf(client, "/login")
    assert client.post(
        "/login", data={"name": "olga", "password": "observer-password", "csrf": csrf}
    ).is_success
    created = client.post(
        "/sets/create",
        data={"csrf": _page_csrf(client, "/sets"), "name": "mine", "scenario": "fpm", "band": "1", **members},
        follow_redirects=False,
    )
    assert created.status_code == 303 and created.headers["location"].startswith("/sets/mine?created=1")
    page = client.get(created.headers["location"]).text
    assert 'id="created"' in page and "Glass C" in page and 'id="delete-set"' not in page  # olga is no admin
    listed = {s["set"]: s for s in json.loads(cli("sets", "--json").stdout)}
    assert [m["name"] for m in listed["mine"]["members"]] == list(members.values())
    assert listed["mine"] == client.get("/api/v1/sets/mine").json()
    refused = client.post(
        "/sets/create", data={"csrf": _page_csrf(client, "/sets"), "name": "mine", **members}
    )
    assert refused.status_code == 422 and "already" in refused.text  # the CLI's message, on the error page
    assert (
        client.post("/sets/mine/delete", data={"csrf": _page_csrf(client, "/sets/mine")}).status_code == 403
    )
    client.cookies.clear()
    as_admin = bearer(tokens["ada"])
    admin_page = client.get("/sets/mine", headers=as_admin).text
    assert 'id="delete-set"' in admin_page
    csrf = admin_page.split('name="csrf" value="')[1].split('"')[0]
    deleted = client.post("/sets/mine/delete", data={"csrf": csrf}, headers=as_admin, follow_redirects=False)
    assert deleted.status_code == 303 and deleted.headers["location"] == "/sets"
    assert "mine" not in {s["set"] for s in json.loads(cli("sets", "--json").stdout)}
    assert 'id="delete-set"' not in client.get("/sets/fpm", headers=as_admin).text  # built-in sets stay
    audit = client.get("/admin/audit", headers=as_admin).text
    assert "set mine" in audit and "delete" in audit


def test_oversized_requests_get_413(http_service):
    client, _, _ = http_service
    big = client.post(
        "/api/v1/budgets",
        content=b"{" + b" " * (2 << 20) + b"}",
        headers={"content-type": "application/json"},
    )
    assert big.status_code == 413 and "max-upload-mb" in big.json()["error"]


def test_a_job_whose_server_stopped_fails_and_a_job_is_claimed_once(ready_url):
    import datetime as dt

    from polstd.services.jobs import fail_stale_jobs, get_job, submit_budget

    engine = make_engine(ready_url)
    uow = UnitOfWork(engine)
    job_id = submit_budget(uow, {"set": "fpm", "band": 1}, "olga")
    with uow.writes():
        claims = [
            uow.jobs.claim(f"server-{k}", dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)) for k in (1, 2)
        ]
        uow.commit()
    assert claims == [job_id, None]
    assert fail_stale_jobs(uow, stale_after_s=60.0) == [job_id]
    job = get_job(uow, job_id)
    assert job["state"] == "failed" and "its server stopped" in job["error"]
    engine.dispose()


def test_a_long_silent_job_keeps_its_heartbeat(ready_url, monkeypatch):
    """A job that reports nothing for longer than the stale threshold (a long screening step) is not taken for
    a dead one: its keep-alive writes the heartbeat while it runs."""
    import datetime as dt
    import time

    from polstd.services import job_execution
    from polstd.services.job_execution import execute_job
    from polstd.services.jobs import fail_stale_jobs, get_job, submit_budget

    engine = make_engine(ready_url)
    uow = UnitOfWork(engine)
    job_id = submit_budget(uow, {"set": "fpm", "band": 1}, "olga")
    with uow.writes():
        uow.jobs.claim("server-1", dt.datetime.now(dt.UTC))
        uow.commit()
    swept: list[list[int]] = []

    def silent_job(job_uow, job, executor):
        for _ in range(4):  # 1.2 s without a word, against a 0.5 s threshold swept by another server
            time.sleep(0.3)
            swept.append(fail_stale_jobs(UnitOfWork(engine), stale_after_s=0.5))
        return {"answer": 42}

    monkeypatch.setitem(job_execution.RUNNERS, "budget", silent_job)
    execute_job(uow, job_id, keep_alive_s=0.1)
    assert swept == [[], [], [], []]
    job = get_job(uow, job_id)
    assert job["state"] == "done" and job["result"] == {"answer": 42}
    engine.dispose()


def test_user_and_token_commands(new_cli):
    assert new_cli("user", "add", "ann", "--role", "guest").exit_code == 1
    assert new_cli("user", "add", "ann", "--role", "observer").exit_code == 0
    assert new_cli("user", "add", "ann", "--role", "observer").stderr.startswith("error: ")
    made = new_cli("token", "create", "ann")
    token = made.stdout.strip().splitlines()[-1]
    assert made.exit_code == 0 and token.startswith("polstd_") and " " not in token
    users = json.loads(new_cli("user", "list", "--json").stdout)
    assert [(u["name"], u["role"], u["disabled"]) for u in users] == [("ann", "observer", False)]
    assert new_cli("user", "disable", "ann").exit_code == 0
    engine = make_engine(new_cli.url)
    from polstd.services.accounts import user_for_token

    assert user_for_token(UnitOfWork(engine), token) is None
    engine.dispose()


def test_a_honir_night_uploaded_as_a_job_is_polstd_ingest_honir(
    service, tmp_path, sqlite_template, monkeypatch
):
    import shutil

    client, cli, tokens = service
    path = glass_c_night(tmp_path)
    files = [("files", ("../../" + path.name, path.read_bytes(), "text/csv"))]
    assert client.post("/api/v1/nights", files=files).status_code == 401
    job = wait_for(
        client, client.post("/api/v1/nights", files=files, headers=bearer(tokens["olga"])).json()["job"]
    )
    assert job["state"] == "done", job["error"]
    result = job["result"]
    (refit,) = result["refits"]
    assert refit["star"] == "Glass C" and refit["changes"]["1"]["before"]["origin"] == "published"
    assert refit["changes"]["1"]["after"]["p"] != refit["changes"]["1"]["before"]["p"]
    # the same file through the command line, on a fresh catalog, gives the same report
    fresh = tmp_path / "fresh.sqlite"
    shutil.copyfile(sqlite_template, fresh)
    expected = json.loads(
        cli_on(f"sqlite:///{fresh}", monkeypatch)("ingest", "honir", str(path), "--json").stdout
    )
    assert result == json.loads(json.dumps(expected).replace(str(tmp_path) + "/", ""))
    nights = client.get("/api/v1/nights").json()
    assert [n["night"] for n in nights] == [result["night"]] and nights[0]["files"] == [path.name]
    assert client.get(f"/api/v1/nights/{result['night']}").json()["source"] == result["source"]
    # the star's measurements name their night (the others none), and its page lists the night and draws
    # it as the strip of the HONIR figure
    measured = client.get("/api/v1/stars/Glass%20C").json()["measurements"]
    by_source = {(m["source"], m["night"]) for m in measured}
    assert (result["source"], result["night"]) in by_source
    assert all(night is None for source, night in by_source if source != result["source"])
    assert f'href="/nights/{result["night"]}"' in client.get("/stars/Glass%20C").text
    strip = client.get("/stars/Glass%20C/visibility.svg", params={"observatory": "honir"}).text
    assert "observed (HONIR nights)" in strip
    again = wait_for(
        client, client.post("/api/v1/nights", files=files, headers=bearer(tokens["olga"])).json()["job"]
    )
    assert again["state"] == "done" and again["result"]["already_ingested"] is True


def test_bad_uploads_are_refused_with_the_clis_messages(http_service, tmp_path):
    client, _, tokens = http_service
    good = glass_c_night(tmp_path, day=2)
    lines = good.read_text().splitlines()
    lines[5] = lines[5].replace(lines[5].split(",")[5], "lots")  # flux_o of the fifth frame
    broken = tmp_path / "broken.csv"
    broken.write_text("\n".join(lines) + "\n")
    upload = [("files", ("broken.csv", broken.read_bytes(), "text/csv"))]
    job = wait_for(
        client, client.post("/api/v1/nights", files=upload, headers=bearer(tokens["olga"])).json()["job"]
    )
    assert job["state"] == "failed" and job["error"].startswith("broken.csv:6: flux_o:"), job["error"]
    assert client.get("/api/v1/nights").json() == []
    for name in ("notes.txt", "..", ".hidden.csv"):
        refused = client.post(
            "/api/v1/nights", files=[("files", (name, b"x", "text/plain"))], headers=bearer(tokens["olga"])
        )
        assert refused.status_code == 422 and refused.json()["field"] == "files", name
    twice = [("files", ("a.csv", b"x", "text/csv")), ("files", ("dir/a.csv", b"y", "text/csv"))]
    assert (
        "uploaded twice"
        in client.post("/api/v1/nights", files=twice, headers=bearer(tokens["olga"])).json()["error"]
    )


def test_visibility_rolls_and_exports_are_the_cli_outputs(http_service, tmp_path):
    client, cli, _ = http_service
    window = ("--start", "2027-01-01", "--end", "2027-03-01")
    api = client.get("/api/v1/visibility", params={"set": "fpm", "start": "2027-01-01", "end": "2027-03-01"})
    assert api.json() == json.loads(cli("visibility", "--set", "fpm", *window, "--json").stdout)
    honir = client.get(
        "/api/v1/visibility",
        params={
            "star": ["Glass C", "HD 98143"],
            "observatory": "honir",
            "start": "2027-01-01",
            "end": "2027-01-10",
        },
    )
    assert honir.json() == json.loads(
        cli(
            "visibility",
            "Glass C",
            "HD 98143",
            "--observatory",
            "honir",
            "--start",
            "2027-01-01",
            "--end",
            "2027-01-10",
            "--json",
        ).stdout
    )
    assert client.get("/api/v1/visibility", params={"star": "Glass C", "set": "fpm"}).status_code == 422
    rolls = client.get("/api/v1/sets/fpm/rolls", params={"start": "2027-01-01", "end": "2027-03-01"})
    assert rolls.json() == json.loads(cli("roll", "fpm", *window, "--json").stdout)
    csv = client.get("/api/v1/exports/corgidrp", params={"band": 1, "set": "fpm"})
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    cli("export", "corgidrp", "--band", "1", "--set", "fpm", str(tmp_path / "corgidrp.csv"))
    import re

    def undated(text: str) -> str:  # the provenance header says when it was written, to the second
        return re.sub(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", "TIME", text)

    assert undated(csv.text) == undated((tmp_path / "corgidrp.csv").read_text()) and "TIME" in undated(
        csv.text
    )
    table = client.get("/api/v1/exports/catalog", params={"format": "ecsv"})
    assert table.status_code == 200 and "# %ECSV" in table.text and "Glass C" in table.text
    assert client.get("/api/v1/exports/catalog", params={"format": "xls"}).status_code == 422


def test_a_watched_sets_budgets_run_again_when_a_night_moves_a_member(service, tmp_path):
    client, cli, tokens = service
    olga = bearer(tokens["olga"])
    body = {"set": "fpm", "band": 1, "realizations": 2000, "seed": 3, "values": "current", "save": True}
    first = wait_for(client, client.post("/api/v1/budgets", json=body, headers=olga).json()["job"])["result"]
    assert client.post("/api/v1/sets/fpm/watch", json={"watched": "yes"}, headers=olga).status_code == 422
    assert client.post("/api/v1/sets/fpm/watch", json={"watched": True}).status_code == 401
    assert (
        client.post("/api/v1/sets/fpm/watch", json={"watched": True}, headers=olga).json()["watched"] is True
    )
    assert client.get("/api/v1/sets/fpm").json()["watched"] is True
    night = glass_c_night(tmp_path, day=3)
    upload = [("files", (night.name, night.read_bytes(), "text/csv"))]
    ingest = wait_for(client, client.post("/api/v1/nights", files=upload, headers=olga).json()["job"])
    (rerun_job,) = ingest["result"]["watched_budget_jobs"]
    rerun = wait_for(client, rerun_job)
    assert rerun["state"] == "done" and rerun["owner"] == "olga"
    second = rerun["result"]
    assert second["config"]["request"] == first["config"]["request"]
    assert second["total"] != first["total"]  # Glass C's current Band 1 value moved
    assert client.get(f"/api/v1/budgets/{first['id']}").json()["stale"] is True
    assert client.get(f"/api/v1/budgets/{second['id']}").json()["stale"] is False
    expected = json.loads(
        cli(
            "budget", "fpm", "--band", "1", "-n", "2000", "--seed", "3", "--values", "current", "--json"
        ).stdout
    )
    stripped = []
    for report in (second, expected):  # the request as each client asked (the CLI passes its text "20")
        copy = json.loads(json.dumps(report))
        copy.pop("id", None)
        copy["config"].pop("request")
        stripped.append(copy)
    assert stripped[0] == stripped[1]
    page = client.get("/sets/fpm").text
    assert f"(run {first['id']} → {second['id']})" in page and "Stop watching" in page
    assert cli("set", "watch", "fpm", "--off").exit_code == 0
    assert client.get("/api/v1/sets/fpm").json()["watched"] is False


def test_a_suggestion_job_is_polstd_set_suggest(http_service):
    client, cli, tokens = http_service
    olga = bearer(tokens["olga"])
    body = {"scenario": "fpm", "band": 1, "top": 2, "confirm": 2, "realizations": 1000, "seed": 4}
    assert client.post("/api/v1/suggest", json=body).status_code == 401
    job = wait_for(client, client.post("/api/v1/suggest", json=body, headers=olga).json()["job"])
    expected = cli(
        "set",
        "suggest",
        "--scenario",
        "fpm",
        "--band",
        "1",
        "--top",
        "2",
        "--confirm",
        "2",
        "-n",
        "1000",
        "--seed",
        "4",
        "--json",
    )
    assert expected.exit_code == 0 and job["state"] == "done", job["error"]  # the built-in pool: one triplet
    result, reference = job["result"], json.loads(expected.stdout)
    for report in (result, reference):  # how long the screening took differs run to run
        report.pop("screening_seconds")
        report.pop("total_seconds")
    assert result == reference and result["triplets"] == 1
    bad = client.post("/api/v1/suggest", json={"scenario": "fpm", "band": 1, "confirm": "many"}, headers=olga)
    assert bad.status_code == 422 and bad.json()["field"] == "confirm"
    bad = client.post(
        "/api/v1/suggest", json={"scenario": "fpm", "band": 1, "common_date": "yes"}, headers=olga
    )
    assert bad.status_code == 422 and bad.json()["field"] == "common_date"
    # Its page shows the ranked triplets with the members' dates (not a budget), and it has no figure.
    page = client.get(f"/jobs/{job['id']}")
    assert page.status_code == 200 and 'id="suggestions"' in page.text and "Budget: set" not in page.text
    best = result["suggestions"][0]
    assert (
        best["weak"] in page.text
        and best["dates"][0] in page.text
        and "each member on its own date" in page.text
    )
    # ... and where the best triplet's values come from (the built-in stars' published predictions here).
    values = page.text.split('id="suggestion-values"')[1].split("</p>")[0]
    for member in best["members"]:
        assert member["star"] in values and member["origin"] in values
    assert client.get(f"/jobs/{job['id']}/figure.svg").status_code == 404


def test_a_private_service_needs_an_account_to_read(ready_sqlite_url):
    engine = make_engine(ready_sqlite_url)
    add_user(UnitOfWork(engine), "rita", "observer")
    token = create_token(UnitOfWork(engine), "rita")[1]
    engine.dispose()
    app = create_app(ServiceSettings(url=ready_sqlite_url, workers=0, private=True))
    with TestClient(app, base_url="http://127.0.0.1") as client:
        assert client.get("/api/v1/stars").status_code == 401
        assert client.get("/", headers={"accept": "text/html"}).status_code == 401
        assert client.get("/login").status_code == 200  # the way in stays open
        assert client.get("/api/v1/stars", headers=bearer(token)).json()["total"] >= 6


def test_a_measurement_table_uploaded_as_a_job_is_polstd_ingest_measurements(
    http_service, tmp_path, sqlite_template, monkeypatch
):
    import shutil

    client, _, tokens = http_service
    table = tmp_path / "survey.csv"
    table.write_text(
        "star,ra,dec,filter,p,p_err,pa,pa_err,reference\n"
        "Glass C,165.798,-77.351,V,6.70,0.05,127.0,0.3,survey\n"
        "Survey 1,10.0,-70.0,R,1.20,0.05,40.0,1.2,survey\n"
    )
    upload = {"file": ("survey.csv", table.read_bytes(), "text/csv")}
    olga = bearer(tokens["olga"])
    assert client.post("/api/v1/ingest/measurements", files=upload).status_code == 401
    job = wait_for(
        client, client.post("/api/v1/ingest/measurements", files=upload, headers=olga).json()["job"]
    )
    assert job["state"] == "done", job["error"]
    fresh = tmp_path / "fresh.sqlite"
    shutil.copyfile(sqlite_template, fresh)
    cli = cli_on(f"sqlite:///{fresh}", monkeypatch)
    expected = json.loads(cli("ingest", "measurements", str(table), "--json").stdout)
    assert job["result"] == json.loads(json.dumps(expected).replace(str(tmp_path) + "/", ""))
    bad = tmp_path / "bad.csv"
    bad.write_text(table.read_text().replace("1.20,0.05", "1.20,-3"))
    failed = wait_for(
        client,
        client.post(
            "/api/v1/ingest/measurements",
            files={"file": ("bad.csv", bad.read_bytes(), "text/csv")},
            headers=olga,
        ).json()["job"],
    )
    assert failed["state"] == "failed" and failed["error"].startswith("bad.csv:3: p_err:"), failed["error"]
    assert client.get("/ingest").status_code == 200


def test_a_star_page_lists_the_sets_it_belongs_to(service):
    client, cli, _ = service
    created = cli(
        *set_create_args("glass-mine", "TYC 3963-164-1", ("Glass C", "TYC 3152-569-1"), force=True),
    )
    assert created.exit_code == 0, created.output
    listed = client.get("/stars/Glass%20C").text
    # built-in first, then by name; each set once although it is joined through its members
    assert 'href="/sets/fpm"' in listed and 'href="/sets/glass-mine"' in listed
    assert listed.index('href="/sets/fpm"') < listed.index('href="/sets/glass-mine"')
    assert listed.count('href="/sets/glass-mine"') == 1 and 'href="/sets/nd"' not in listed
    assert 'href="/sets/nd"' in client.get("/stars/HD%2098143").text


def test_the_set_page_recommends_the_honir_followup_as_the_cli_does(http_service):
    client, cli, _ = http_service
    page = client.get("/sets/fpm")
    assert 'id="followup"' in page.text
    # each member's visit from the exposure model, as polstd etc gives it (0.33 %, the set's noise)
    exposures = page.text.split('id="exposures"', 1)[1].split("</table>", 1)[0]
    etc = json.loads(cli("etc", "Glass C", "--band", "4", "--noise", "0.33", "--json").stdout)
    assert f"<td>{etc['frames']} × " in exposures and str(round(etc["visit_wall_s"])) in exposures
    assert exposures.count("<tr>") == 1 + 2 * 3  # the header, then Bands 1 and 4 for the three members
    params = {"band": 1, "goal_pp": 1.95, "start": "2026-12-24", "realizations": 2000}
    api = client.get("/api/v1/sets/fpm/followup", params=params)
    assert api.status_code == 200
    expected = json.loads(
        cli(
            "plan",
            "followup",
            "fpm",
            "--band",
            "1",
            "--goal-pp",
            "1.95",
            "--start",
            "2026-12-24",
            "-n",
            "2000",
            "--json",
        ).stdout
    )
    assert api.json() == expected
    shown = client.get("/sets/fpm/followup", params={"band": 1, "goal_pp": 1.95})
    assert shown.status_code == 200 and 'id="recommendations"' in shown.text and "Glass C" in shown.text
    too_big = client.get("/api/v1/sets/fpm/followup", params={**params, "realizations": 10**6})
    assert too_big.status_code == 422 and "20000" in too_big.text.replace(",", "")


def test_a_plan_in_time_runs_as_a_job_and_its_page_shows_the_visits(http_service):
    client, cli, tokens = http_service
    body = {"band": 4, "goal_pp": 2.0, "realizations": 4000, "screen_realizations": 1000}
    submitted = client.post("/api/v1/sets/nd/plan", json=body, headers=bearer(tokens["olga"]))
    assert submitted.status_code == 202, submitted.text
    job = wait_for(client, submitted.json()["job"], timeout_s=240)
    assert job["state"] == "done", job
    expected = json.loads(
        cli(
            "plan", "nd", "--band", "4", "--goal-pp", "2.0", "-n", "4000", "--screen-n", "1000", "--json"
        ).stdout
    )
    result = job["result"]
    assert result["time"]["total_s"] == pytest.approx(expected["time"]["total_s"])
    assert result["calibrator_noise_pct"] == expected["calibrator_noise_pct"] and result["time"]["goal_met"]
    page = client.get(f"/jobs/{job['id']}").text
    assert 'id="plan-visits"' in page and "HD 175634" in page
    assert (
        client.post(
            "/api/v1/sets/nd/plan", json={"band": 4, "goal_pp": -1}, headers=bearer(tokens["olga"])
        ).status_code
        == 422
    )
    anonymous = client.post("/api/v1/sets/nd/plan", json={"band": 4})
    assert anonymous.status_code == 401
    assert 'id="run-plan"' in client.get("/sets/nd").text
