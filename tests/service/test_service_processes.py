"""``polstd serve --processes 2``: two real uvicorn server processes on one port, each building its
application from the settings its supervisor gave it and listening on a socket of its own, and one job
thread, in the supervisor, for the service (its jobs in-thread here: ``--workers 0``)."""

from __future__ import annotations

import http.client
import json
import os
import signal
import socket
import statistics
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


def _start(url: str, port: int, log_path, *extra: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "polstd_cli.main", "serve", "--port", str(port), "--workers", "0"]
    return subprocess.Popen(
        [*command, "--processes", "2", *extra],
        env={**os.environ, "POLSTD_DB": url},
        stdout=log_path.open("w"),
        stderr=subprocess.STDOUT,
    )


def _wait_until_serving(process: subprocess.Popen, port: int, log_path, timeout_s: float = 90) -> set[int]:
    """The two server processes, once each has answered (each request on a new connection: the kernel
    hands them to either process that listens already)."""
    answered: set[int] = set()
    deadline = time.monotonic() + timeout_s
    while len(answered) < 2:
        assert time.monotonic() < deadline and process.poll() is None, log_path.read_text()
        try:
            answered.add(_get(f"http://127.0.0.1:{port}/healthz")["process"])
        except OSError:
            time.sleep(0.2)
    return answered


def _process_of(connection: http.client.HTTPConnection) -> int:
    connection.request("GET", "/healthz")
    return json.loads(connection.getresponse().read())["process"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_REUSEPORT spreads connections on Linux")
def test_connections_made_together_are_spread_over_the_processes(ready_sqlite_url, tmp_path):
    """uvicorn's processes shared one socket and the first awake took every waiting connection: 20 clients
    that connected together were all answered by one process in 5 tries of 6.  With a socket per process
    the kernel spreads them (40 connections: each process gets 8 or more but for a chance of 4×10⁻⁵)."""
    port, log_path = _free_port(), tmp_path / "serve.log"
    process = _start(ready_sqlite_url, port, log_path)
    try:
        _wait_until_serving(process, port, log_path)
        connections = [http.client.HTTPConnection("127.0.0.1", port, timeout=30) for _ in range(40)]
        for connection in connections:
            connection.connect()
        processes = [_process_of(c) for c in connections]
        counts = sorted(processes.count(pid) for pid in set(processes))
        assert len(counts) == 2 and counts[0] >= 8, counts
        # Nagle's algorithm is off on every connection: a response does not wait for the client's delayed
        # acknowledgement (40 ms a request when the listening sockets were made without IPPROTO_TCP).
        elapsed = []
        for _ in range(15):
            start = time.perf_counter()
            connections[0].request("GET", "/static/polstd.css")
            connections[0].getresponse().read()
            elapsed.append(time.perf_counter() - start)
        assert statistics.median(elapsed) < 0.025, elapsed
        for connection in connections:
            connection.close()
    finally:
        process.terminate()
        process.wait(60)


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="reads the process tree from /proc")
def test_server_processes_stop_when_the_supervisor_is_killed(ready_sqlite_url, tmp_path):
    port, log_path = _free_port(), tmp_path / "serve.log"
    process = _start(ready_sqlite_url, port, log_path)
    try:
        _wait_until_serving(process, port, log_path)
        servers = _children(process.pid)
        assert len(servers) >= 2
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(60)
    deadline = time.monotonic() + 20
    while any(_alive(pid) for pid in servers):
        assert time.monotonic() < deadline, [pid for pid in servers if _alive(pid)]
        time.sleep(0.1)


def test_a_port_in_use_is_one_line_naming_the_flag(ready_sqlite_url, tmp_path, cli):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        many = cli("serve", "--port", str(port), "--processes", "2", "--workers", "0")
        one = cli("serve", "--port", str(port), "--workers", "0")
    for result in (many, one):
        assert result.exit_code == 1 and len(result.stderr.splitlines()) == 1, result.stderr
        assert "--port" in result.stderr and "in use" in result.stderr
    for bad in ("99999", "-1"):
        result = cli("serve", "--port", bad, "--processes", "2", "--workers", "0")
        assert result.exit_code == 1 and result.stderr.splitlines() == [
            f"error: --port: must be 0 to 65535, got {bad}"
        ], result.stderr
    result = cli("serve", "--host", "192.0.2.1", "--workers", "0")  # TEST-NET-1: no address of this machine
    assert result.exit_code == 1 and len(result.stderr.splitlines()) == 1, result.stderr
    assert "--host" in result.stderr and "cannot be bound" in result.stderr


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


#: ``polstd serve`` as it runs where the ``distributed`` extra was not installed: Dask cannot be imported.
WITHOUT_DASK = (
    "import sys; sys.modules.update(dict.fromkeys(['dask', 'dask.distributed', 'distributed'])); "
    "from polstd_cli.main import main; sys.argv[0] = 'polstd'; main()"
)


def test_serve_without_dask_runs_its_jobs_in_process(ready_sqlite_url, tmp_path):
    """`pip install .` alone gives no Dask: the default `polstd serve` (one Dask worker) must still run jobs
    (in its job thread), and /healthz say so, not 503 for ever (.ci/run also checks a real plain install)."""
    engine = make_engine(ready_sqlite_url)
    add_user(UnitOfWork(engine), "olga", "observer")
    token = create_token(UnitOfWork(engine), "olga")[1]
    engine.dispose()
    port, log_path = _free_port(), tmp_path / "serve.log"
    process = subprocess.Popen(
        [sys.executable, "-c", WITHOUT_DASK, "serve", "--port", str(port)],
        env={**os.environ, "POLSTD_DB": ready_sqlite_url},
        stdout=log_path.open("w"),
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 90
        while True:
            assert time.monotonic() < deadline and process.poll() is None, log_path.read_text()
            try:
                health = _get(f"http://127.0.0.1:{port}/healthz")
                break
            except OSError:
                time.sleep(0.2)
        assert health["ok"] and health["jobs"]["backend"] == "in-process"
        assert "Dask is not installed" in health["jobs"]["note"]
        body = json.dumps({"set": "fpm", "band": 1, "realizations": 1000}).encode()
        headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
        request = urllib.request.Request(
            f"http://127.0.0.1:{port}/api/v1/budgets", data=body, headers=headers
        )
        with urllib.request.urlopen(request, timeout=30) as answer:
            job_id = json.loads(answer.read())["job"]
        while (job := _get(f"http://127.0.0.1:{port}/api/v1/jobs/{job_id}"))["state"] in (
            "queued",
            "running",
        ):
            assert time.monotonic() < deadline, job
            time.sleep(0.2)
        assert job["state"] == "done" and job["result"]["set"] == "fpm"
    finally:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=30)
