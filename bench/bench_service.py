"""Load on ``polstd serve`` (loopback only): catalog pages and star pages under 20 concurrent clients while a
HONIR night is ingested and a budget runs.

Issue 13's targets: no errors; p95 ≤ 150 ms for a star page and ≤ 100 ms for a catalog page of 50 rows, on a
10,000-star PostgreSQL catalog.  The baseline printed beside them is the same pages asked one at a time by one
client on the idle server.  Run with ``python bench/bench_service.py --url postgresql+psycopg://... [--processes N]`` (a
database the user may create tables in: it is filled with ``--stars`` synthetic stars first), or without
``--url`` on a temporary SQLite catalog.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from urllib.parse import quote

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def write_catalog(path: Path, stars: int, seed: int = 13) -> None:
    """One V measurement per star (one-band fits, so the ingest is quick), |β| > 54° not enforced."""
    rng = np.random.default_rng(seed)
    ra, dec = rng.uniform(0, 360, stars), np.rad2deg(np.arcsin(rng.uniform(-1, 1, stars)))
    with path.open("w") as handle:
        handle.write("star,ra,dec,filter,p,p_err,pa,pa_err,reference\n")
        for k in range(stars):
            p = rng.uniform(0.05, 6.0)
            handle.write(
                f"Bench {k},{ra[k]:.6f},{dec[k]:.6f},V,{p:.4f},0.05,{rng.uniform(0, 180):.2f},0.7,bench\n"
            )


def fill(url: str, stars: int, folder: Path) -> str:
    """Migrate, ingest the stars, add an observer; returns the observer's token."""
    from polstd.db import UnitOfWork
    from polstd.services.accounts import add_user, create_token
    from polstd.services.database import open_catalog
    from polstd.services.measurement_ingest import ingest_measurements

    engine, _ = open_catalog(url)
    path = folder / "bench-stars.csv"
    write_catalog(path, stars)
    ingest_measurements(UnitOfWork(engine), path)
    add_user(UnitOfWork(engine), "bench", "observer")
    token = create_token(UnitOfWork(engine), "bench")[1]
    engine.dispose()
    return token


def start_server(url: str, log: Path, processes: int = 1) -> tuple[subprocess.Popen, int]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "POLSTD_DB": url}
    process = subprocess.Popen(
        [
            *(sys.executable, "-m", "polstd_cli.main", "serve", "--port", str(port), "--workers", "1"),
            *("--processes", str(processes)),
        ],
        env=env,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
            connection.request("GET", "/healthz")
            if connection.getresponse().status == 200:
                return process, port
        except OSError:
            time.sleep(0.3)
    process.kill()
    raise SystemExit(f"the server did not start: {log.read_text()[-2000:]}")


def page_paths(stars: int, rng: random.Random) -> tuple[str, str]:
    kind = rng.choice(("catalog", "star"))
    if kind == "star":
        return kind, f"/stars/{quote(f'Bench {rng.randrange(stars)}')}"
    choice = rng.random()
    if choice < 0.4:
        return kind, f"/?search={quote(f'bench {rng.randrange(stars)}')}"
    if choice < 0.7:
        return kind, f"/?sort={rng.choice(['-p_pct', 'gaia_g', 'dec_deg'])}&page={rng.randint(1, 20)}"
    return kind, f"/?class={rng.choice(['polarized', 'weak'])}&page={rng.randint(1, 5)}"


def client_loop(
    port: int, stars: int, until: float, seed: int, out: list, errors: list, served_by: list | None = None
) -> None:
    rng = random.Random(seed)
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    if served_by is not None:  # which server process this client's connection went to (not timed)
        connection.request("GET", "/healthz")
        served_by.append(json.loads(connection.getresponse().read())["process"])
    while time.monotonic() < until:
        kind, path = page_paths(stars, rng)
        start = time.perf_counter()
        try:
            connection.request("GET", path, headers={"Accept": "text/html"})
            response = connection.getresponse()
            response.read()
            elapsed = time.perf_counter() - start
            if response.status != 200:
                errors.append((path, response.status))
            out.append((kind, elapsed))
        except OSError as exc:
            errors.append((path, repr(exc)))
            connection = http.client.HTTPConnection("127.0.0.1", port, timeout=30)


def background_work(port: int, token: str, folder: Path) -> dict:
    """A HONIR night (upload) and a budget (N = 2×10⁶), both as jobs, while the clients run."""
    from honir_generator import glass_c_night

    night = glass_c_night(folder)
    boundary = uuid.uuid4().hex
    body = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="files"; filename="{night.name}"\r\n'
            "Content-Type: text/csv\r\n\r\n"
        ).encode()
        + night.read_bytes()
        + f"\r\n--{boundary}--\r\n".encode()
    )
    headers = {"Authorization": f"Bearer {token}"}
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    connection.request(
        "POST",
        "/api/v1/nights",
        body,
        {**headers, "Content-Type": f"multipart/form-data; boundary={boundary}"},
    )
    night_job = json.loads(connection.getresponse().read())["job"]
    budget = json.dumps({"set": "fpm", "band": 1, "realizations": 2_000_000, "seed": 1}).encode()
    connection.request("POST", "/api/v1/budgets", budget, {**headers, "Content-Type": "application/json"})
    return {"night": night_job, "budget": json.loads(connection.getresponse().read())["job"]}


def job_states(port: int, jobs: dict) -> dict:
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    states = {}
    for label, job_id in jobs.items():
        connection.request("GET", f"/api/v1/jobs/{job_id}")
        job = json.loads(connection.getresponse().read())
        states[label] = (job["state"], job["started"], job["finished"])
    return states


def p95(values: list[float]) -> float:
    return float(np.percentile(values, 95)) if values else float("nan")


def summary(samples: list, kind: str) -> tuple[int, float, float, float]:
    values = [1000 * t for k, t in samples if k == kind]
    return (
        len(values),
        statistics.median(values) if values else float("nan"),
        p95(values),
        max(values, default=float("nan")),
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--url", help="catalog database URL [a temporary SQLite file]")
    parser.add_argument("--stars", type=int, default=10_000)
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--processes", type=int, default=1, help="polstd serve --processes")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        url = args.url or f"sqlite:///{folder / 'bench.sqlite'}"
        start = time.perf_counter()
        token = fill(url, args.stars, folder)
        print(
            f"catalog: {args.stars:,} stars on {url.split('@')[-1].split('://')[0]} in {time.perf_counter() - start:.0f} s"
        )
        server, port = start_server(url, folder / "serve.log", args.processes)
        try:
            baseline: list = []
            client_loop(port, args.stars, time.monotonic() + min(10.0, args.seconds), 99, baseline, [])
            jobs = background_work(port, token, folder)
            samples: list = []
            errors: list = []
            served_by: list = []
            until = time.monotonic() + args.seconds
            threads = [
                threading.Thread(
                    target=client_loop, args=(port, args.stars, until, k, samples, errors, served_by)
                )
                for k in range(args.clients)
            ]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            states = job_states(port, jobs)
        finally:
            server.terminate()
            server.wait(30)
    print(
        f"{args.clients} clients for {args.seconds:.0f} s, {args.processes} server process(es); "
        f"jobs meanwhile: {states}"
    )
    split = sorted((served_by.count(pid) for pid in set(served_by)), reverse=True)
    print(f"clients per server process (the kernel spreads the connections): {split}")
    print(f"errors: {len(errors)}" + (f" (first: {errors[:3]})" if errors else ""))
    print(
        f"{'page':10s} {'requests':>9s} {'median ms':>10s} {'p95 ms':>8s} {'max ms':>8s}  {'baseline p95 ms (1 client, idle)':>32s}  target"
    )
    for kind, target in (("star", 150.0), ("catalog", 100.0)):
        n, median, high, worst = summary(samples, kind)
        _, _, base, _ = summary(baseline, kind)
        verdict = "met" if high <= target and not errors else "NOT met"
        print(
            f"{kind:10s} {n:9d} {median:10.1f} {high:8.1f} {worst:8.1f}  {base:32.1f}  p95 ≤ {target:.0f} ms: {verdict}"
        )


if __name__ == "__main__":
    main()
