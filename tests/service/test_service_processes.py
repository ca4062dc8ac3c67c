"""``polstd serve --processes 2``: two real uvicorn server processes on one port, each building its
application from the settings its supervisor gave it, and one job thread, in the supervisor, for the service
(its jobs in-thread here: ``--workers 0``)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from polstd.db import UnitOfWork, make_engine
from polstd.services.accounts import add_user, create_token


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str, headers: dict | None = None) -> dict:
    request = urllib.request.Request(url, headers=headers or {})
    with urllib.request.urlopen(request, timeout=10) as answer:
        return json.loads(answer.read())


def _children(pid: int) -> set[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as handle:
        return {int(p) for p in handle.read().split()}


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="reads the process tree from /proc")
def test_two_server_processes_answer_and_the_supervisor_runs_the_jobs(ready_sqlite_url, tmp_path):
    engine = make_engine(ready_sqlite_url)
    add_user(UnitOfWork(engine), "olga", "observer")
    token = create_token(UnitOfWork(engine), "olga")[1]
    engine.dispose()
    port, base = _free_port(), None
    log = (tmp_path / "serve.log").open("w")
    command = [sys.executable, "-m", "polstd_cli.main", "serve", "--port", str(port), "--workers", "0"]
    process = subprocess.Popen(
        [*command, "--processes", "2"],
        env={**os.environ, "POLSTD_DB": ready_sqlite_url},
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        answered: set[int] = set()
        deadline = time.monotonic() + 90
        while len(answered) < 2:  # each request on a new connection: the kernel hands them to either
            assert time.monotonic() < deadline and process.poll() is None, (
                tmp_path / "serve.log"
            ).read_text()
            try:
                health = _get(base + "/healthz")
            except OSError:
                time.sleep(0.2)
                continue
            assert health["ok"] and health["jobs"]["runner"].startswith("the process that started this one")
            answered.add(health["process"])
        assert answered <= _children(process.pid)  # the server processes are the supervisor's children
        headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
        body = json.dumps({"set": "fpm", "band": 1, "realizations": 2000, "seed": 7}).encode()
        request = urllib.request.Request(base + "/api/v1/budgets", data=body, headers=headers)
        with urllib.request.urlopen(request, timeout=10) as answer:
            assert answer.status == 202
            job_id = json.loads(answer.read())["job"]
        while (job := _get(f"{base}/api/v1/jobs/{job_id}", headers))["state"] not in ("done", "failed"):
            assert time.monotonic() < deadline + 60
            time.sleep(0.3)
        assert job["state"] == "done", job["error"]
        assert job["result"]["set"] == "fpm" and job["result"]["realizations"] == 2000
    finally:
        servers = _children(process.pid) if process.poll() is None else set()
        process.terminate()
        process.wait(60)
    deadline = time.monotonic() + 20  # nothing left behind (multiprocessing's resource tracker, a child too,
    while any(_alive(pid) for pid in servers):  # leaves when it sees its parent gone)
        assert time.monotonic() < deadline, [pid for pid in servers if _alive(pid)]
        time.sleep(0.1)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_processes_must_be_one_or_more(cli):
    result = cli("serve", "--processes", "0")
    assert result.exit_code == 1 and "--processes" in result.stderr and len(result.stderr.splitlines()) == 1
