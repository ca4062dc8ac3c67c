"""Distributed execution on a real ``dask.distributed`` cluster on 127.0.0.1: the same numbers as in process.

* a LocalCluster of two worker processes (started by :class:`polstd.execution.DaskExecutor`): a budget
  (one target and a grid of targets) and a plan's confirmation are identical to the in-process ones;
* ``dask scheduler`` and ``dask worker`` started as commands, and ``polstd budget --scheduler ADDRESS``
  against them: the same JSON as without it.
"""

import json
import os
import subprocess
import sys
import time

import pytest
from helpers import fpm_calibrators

pytest.importorskip("dask.distributed")

from polstd.budget.engine import BudgetInputs, run_budget, run_budget_grid  # noqa: E402
from polstd.budget.targets import DEFAULT_PA_GRID_DEG, TargetGrid  # noqa: E402
from polstd.db import UnitOfWork, make_engine  # noqa: E402
from polstd.errors import InputError  # noqa: E402
from polstd.execution import DaskExecutor, executor_for  # noqa: E402
from polstd.polarimetry.mueller import resolve_mueller  # noqa: E402
from polstd.services.plans import PlanRequest, plan_set  # noqa: E402

FPM = fpm_calibrators()


@pytest.fixture(scope="module")
def cluster():
    with DaskExecutor(workers=2) as executor:
        assert executor.workers() == 2 and executor.address.startswith("tcp://127.0.0.1:")
        yield executor


def _inputs() -> BudgetInputs:
    return BudgetInputs(
        calibrators=FPM, mueller=resolve_mueller("model", "1").matrix, rolls_deg=(148.4, 178.4)
    )


def test_budget_on_two_workers_is_identical_to_in_process(cluster):
    here = run_budget(_inputs(), 50_000, 17, chunk_size=8192)
    there = run_budget(_inputs(), 50_000, 17, chunk_size=8192, executor=cluster)
    assert there.total == here.total and there.terms == here.terms


def test_grid_budget_on_two_workers_is_identical_to_in_process(cluster):
    grid = TargetGrid((5.0, 20.0), DEFAULT_PA_GRID_DEG)
    here = run_budget_grid(_inputs(), grid, 6000, 3, chunk_size=2000)
    there = run_budget_grid(_inputs(), grid, 6000, 3, chunk_size=2000, executor=cluster)
    assert [p.total for p in there.points] == [p.total for p in here.points]
    assert [p.terms for p in there.points] == [p.terms for p in here.points]


def test_plan_on_two_workers_is_identical_to_in_process(cluster, ready_sqlite_url):
    engine = make_engine(ready_sqlite_url)
    # A three-month period keeps the search short; the confirmation still runs every term on the workers.
    request = PlanRequest(
        set_name="fpm",
        band=1,
        start="2027-01-01",
        end="2027-02-15",
        realizations=1000,
        screen_realizations=300,
        seed=8,
    )
    here = plan_set(UnitOfWork(engine), request).to_dict()
    there = plan_set(UnitOfWork(engine), request, executor=cluster).to_dict()
    for key in ("members", "before", "after", "summary"):
        assert there[key] == here[key]
    engine.dispose()


def test_bad_cluster_requests_are_clear_errors():
    with pytest.raises(InputError) as error:
        executor_for(0, None)
    assert error.value.field == "workers"
    with pytest.raises(InputError) as error:
        executor_for(2, "tcp://127.0.0.1:1")
    assert error.value.field == "workers"


def _wait_for(path, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > 0:
            return json.loads(path.read_text())
        time.sleep(0.2)
    raise AssertionError(f"{path} was not written")


def test_polstd_budget_on_a_cluster_started_with_the_dask_commands(cli, tmp_path):
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    scheduler = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dask",
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    worker = None
    try:
        address = _wait_for(scheduler_file)["address"]
        worker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "dask",
                "worker",
                address,
                "--nworkers",
                "2",
                "--nthreads",
                "1",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        args = ("budget", "fpm", "--band", "1", "-n", "20000", "--seed", "4", "--target-pa", "0,90", "--json")
        here = json.loads(cli(*args).stdout)
        deadline = time.monotonic() + 60
        while True:  # the workers register with the scheduler in their own time
            result = cli(*args, "--scheduler", address)
            if result.exit_code == 0 or time.monotonic() > deadline:
                break
            time.sleep(1)
        assert result.exit_code == 0, result.output
        assert f"running on Dask cluster at {address}" in result.stderr
        there = json.loads(result.stdout)
        assert there["summary"] == here["summary"] and there["targets"] == here["targets"]
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
                process.wait(timeout=30)


def test_fit_all_on_two_workers_stores_the_same_fits_as_in_process(cluster, sqlite_template, tmp_path):
    import shutil

    from sqlalchemy import select

    from polstd.db import session_scope
    from polstd.db.models import SerkowskiFit
    from polstd.services.refits import refit_stars

    fits = []
    for name, executor in (("here", None), ("cluster", cluster)):
        shutil.copy(sqlite_template, tmp_path / f"{name}.sqlite")
        engine = make_engine(f"sqlite:///{tmp_path / name}.sqlite")
        summaries = refit_stars(UnitOfWork(engine), all_stars=True, executor=executor)
        with session_scope(engine) as session:
            rows = session.scalars(
                select(SerkowskiFit).where(SerkowskiFit.is_current).order_by(SerkowskiFit.star_id)
            ).all()
            fits.append(
                [
                    (f.star_id, f.status, f.p_max, f.p_max_err, f.lambda_max_nm, f.pa, f.provenance)
                    for f in rows
                ]
            )
        assert summaries
        engine.dispose()
    assert fits[0] == fits[1] and len(fits[0]) >= 6


def test_a_service_job_runs_whole_on_a_dask_worker(cluster, ready_sqlite_url, monkeypatch):
    """What ``polstd serve`` does with a cluster: the job (here a budget) runs on a worker, with its own
    engine, and stores the CLI's JSON as its result."""
    from helpers import cli_on

    from polstd.services.job_execution import claim_next_job, execute_job_at
    from polstd.services.jobs import get_job, submit_budget

    engine = make_engine(ready_sqlite_url)
    uow = UnitOfWork(engine)
    job_id = submit_budget(uow, {"set": "fpm", "band": 1, "realizations": 3000, "seed": 11}, "olga")
    assert claim_next_job(uow, "test-server") == job_id
    cluster.client.submit(execute_job_at, ready_sqlite_url, job_id, pure=False).result()
    job = get_job(uow, job_id)
    engine.dispose()
    cli = cli_on(ready_sqlite_url, monkeypatch)
    expected = json.loads(cli("budget", "fpm", "--band", "1", "-n", "3000", "--seed", "11", "--json").stdout)
    assert job["state"] == "done" and job["progress"] == 1.0 and job["result"] == expected


def test_suggestion_on_one_and_two_workers_is_identical_to_in_process(cluster, ready_sqlite_url, monkeypatch):
    from pool_generator import add_pool

    from polstd.budget import plan_screening
    from polstd.db import session_scope
    from polstd.services.set_suggestion import suggest_sets

    engine = make_engine(ready_sqlite_url)
    with session_scope(engine) as session:
        add_pool(session, 6, 14, planted=True, selection="pool")
    monkeypatch.setattr(plan_screening, "PAIRS_PER_TASK", 20)  # several screening tasks on the workers
    options = {"selection": "pool", "top": 3, "confirm": 6, "realizations": 3000, "seed": 5}

    def ranked(executor=None):
        result = suggest_sets(UnitOfWork(engine), "fpm", 1, executor=executor, **options)
        for key in ("screening_seconds", "total_seconds"):
            result.pop(key)
        return result

    here = ranked()
    with DaskExecutor(workers=1) as one:
        assert ranked(one) == here
    assert ranked(cluster) == here
    engine.dispose()


def test_visibility_of_many_stars_on_the_cluster_is_identical_to_in_process(
    cluster, ready_sqlite_url, monkeypatch
):
    from polstd.api.catalog import Catalog
    from polstd.observing import visibility

    monkeypatch.setattr(visibility, "TARGETS_PER_TASK", 2)  # the built-in sets' stars in several tasks
    catalog = Catalog(ready_sqlite_url)
    names = ["TYC 3963-164-1", "TYC 3152-569-1", "Glass C", "HD 175634", "HD 98143"]
    here = catalog.visibility(names, "roman", "2027-01-01", "2027-06-30").to_dict()
    there = catalog.visibility(names, "roman", "2027-01-01", "2027-06-30", executor=cluster).to_dict()
    assert there == here and len(here["stars"]) == 5
    ground = catalog.visibility(names[:3], "honir", "2027-01-01", "2027-01-20").to_dict()
    assert (
        catalog.visibility(names[:3], "honir", "2027-01-01", "2027-01-20", executor=cluster).to_dict()
        == ground
    )
