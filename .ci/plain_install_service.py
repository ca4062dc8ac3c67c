"""CI check: a plain `pip install .` (no extras) gives a working CLI and `polstd serve`.

Run with the plain install's Python: `VENV/bin/python .ci/plain_install_service.py`. It checks that Dask is
absent, runs a budget from the CLI, then starts `polstd serve` with its defaults on 127.0.0.1, submits a
budget job with a token and waits for its result. Only the standard library and the installed polstd.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

BIN = Path(sys.executable).parent


def polstd(*args: str, env: dict[str, str], stdin: str | None = None) -> str:
    done = subprocess.run(
        [str(BIN / "polstd"), *args], env=env, input=stdin, capture_output=True, text=True, timeout=600
    )
    if done.returncode != 0:
        sys.exit(f"polstd {' '.join(args)} failed: {done.stderr}")
    return done.stdout


def get(url: str, headers: dict[str, str] | None = None, data: bytes | None = None) -> dict:
    request = urllib.request.Request(url, data=data, headers=headers or {})
    with urllib.request.urlopen(request, timeout=30) as answer:
        return json.loads(answer.read())


def main() -> None:
    if importlib.util.find_spec("dask") is not None:
        sys.exit("the plain install has Dask: it is not the install this check is for")
    folder = Path(tempfile.mkdtemp(prefix="polstd-plain-"))
    env = {**os.environ, "POLSTD_DB": f"sqlite:///{folder / 'catalog.sqlite'}"}
    report = json.loads(polstd("budget", "fpm", "--band", "1", "-n", "2000", "--json", env=env))
    assert report["set"] == "fpm", report
    polstd("user", "add", "ci", "--role", "observer", env=env)
    token = polstd("token", "create", "ci", env=env).strip().splitlines()[-1]
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    log = (folder / "serve.log").open("w")
    server = subprocess.Popen(
        [str(BIN / "polstd"), "serve", "--port", str(port)], env=env, stdout=log, stderr=log
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            if server.poll() is not None or time.monotonic() > deadline:
                sys.exit("polstd serve did not start: " + (folder / "serve.log").read_text())
            try:
                health = get(f"{base}/healthz")
                break
            except OSError:
                time.sleep(0.3)
        assert health["ok"] and health["jobs"]["backend"] == "in-process", health
        body = json.dumps({"set": "fpm", "band": 1, "realizations": 2000}).encode()
        headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
        job_id = get(f"{base}/api/v1/budgets", headers, body)["job"]
        while (job := get(f"{base}/api/v1/jobs/{job_id}"))["state"] in ("queued", "running"):
            if time.monotonic() > deadline:
                sys.exit(f"the job did not finish: {job}")
            time.sleep(0.3)
        assert job["state"] == "done" and job["result"]["set"] == "fpm", job
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=30)
    print(f"plain install: CLI budget and polstd serve job done ({health['jobs']['note']})")


if __name__ == "__main__":
    main()
