"""A real ``polstd serve`` (uvicorn; its jobs in its job thread, ``--workers 0``: jobs on a Dask worker are
tests/integration/test_distributed.py's) driven by a real headless Chromium (Debian's ``chromium``, through
Playwright's ``executable_path``): search, a star page and its figure,
refused writes when signed out, signing in, a HONIR night uploaded and its before → after predictions, a
budget submitted from a set page and watched to its end.

Screenshots of the pages go to ``$POLSTD_SCREENSHOTS`` when set (``docs/screenshots`` holds the latest).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from polstd.db import UnitOfWork, make_engine
from polstd.services.accounts import add_user

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server(ready_sqlite_url, tmp_path):
    """The base URL of a ``polstd serve`` process on a ready catalog with the account olga (observer)."""
    engine = make_engine(ready_sqlite_url)
    add_user(UnitOfWork(engine), "olga", "observer", "observer-password")
    engine.dispose()
    port = _free_port()
    log = (tmp_path / "serve.log").open("w")
    env = {**os.environ, "POLSTD_DB": ready_sqlite_url}
    process = subprocess.Popen(
        [sys.executable, "-m", "polstd_cli.main", "serve", "--port", str(port), "--workers", "0"],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            with urllib.request.urlopen(base + "/healthz", timeout=2) as answer:
                if answer.status == 200:
                    break
        except OSError:
            pass
        if time.monotonic() > deadline or process.poll() is not None:
            process.kill()
            raise AssertionError((tmp_path / "serve.log").read_text()[-3000:])
        time.sleep(0.3)
    yield base
    process.terminate()
    process.wait(30)


def _shoot(page, name: str) -> None:
    folder = os.environ.get("POLSTD_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(folder) / f"{name}.png"), full_page=True)


def _image_drawn(page, selector: str) -> bool:
    page.wait_for_function(f"document.querySelector('{selector}').complete", timeout=30_000)
    return page.eval_on_selector(selector, "img => img.naturalWidth > 0")


@pytest.mark.skipif(
    CHROMIUM is None and os.environ.get("CI") != "true", reason="Debian's chromium is not installed"
)
def test_search_star_page_sign_in_and_a_budget_watched_to_its_end(server, tmp_path):
    from honir_generator import glass_c_night
    from playwright.sync_api import sync_playwright

    night_file = glass_c_night(tmp_path)

    assert CHROMIUM is not None, "CI installs Debian's chromium"
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.goto(server + "/")
        page.fill("input[name=search]", "glass")
        page.click("form.filters button")
        assert page.inner_text("#count").startswith("1 star")
        assert _image_drawn(page, "#sky")
        _shoot(page, "catalog")
        page.click("#stars a:text('Glass C')")
        assert page.inner_text("h1") == "Glass C"
        assert _image_drawn(page, "#serkowski")
        assert "B1" in page.inner_text("#predictions") and "published" in page.inner_text("#fit-history")
        _shoot(page, "star")

        page.goto(server + "/sets/fpm")
        assert page.is_disabled("#run-budget input[name=save]")
        refused = page.evaluate(
            "fetch('/api/v1/sets', {method: 'POST', headers: {'content-type': 'application/json'},"
            " body: JSON.stringify({name: 'x'})}).then(r => r.status)"
        )
        assert refused == 401

        page.goto(server + "/login")
        page.fill("input[name=name]", "olga")
        page.fill("input[name=password]", "observer-password")
        page.click("form.stacked button")
        assert "olga (observer)" in page.inner_text("header")

        page.goto(server + "/nights")
        page.set_input_files("#upload-night input[name=files]", str(night_file))
        page.click("#upload-night button")
        page.wait_for_selector("#state[data-final=true]", timeout=120_000)
        assert page.inner_text("#state") == "done", page.inner_text("main")
        refits = page.inner_text("#refits")
        assert (
            "Glass C" in refits
            and "B1" in refits
            and "published" not in page.inner_text("#refits td:nth-child(5)")
        )
        _shoot(page, "night")

        page.goto(server + "/sets/fpm")
        _shoot(page, "set")
        page.fill("#run-budget input[name=realizations]", "20000")
        page.check("#run-budget input[name=save]")
        page.click("#run-budget button")
        page.wait_for_selector("#state[data-final=true]", timeout=120_000)
        assert page.inner_text("#state") == "done"
        assert "Total LPF rms" in page.inner_text("#budget") and "saved as run" in page.inner_text("h2")
        assert _image_drawn(page, "#budget-figure")
        _shoot(page, "job")
        page.goto(server + "/jobs")
        assert "olga" in page.inner_text("main")
        browser.close()
