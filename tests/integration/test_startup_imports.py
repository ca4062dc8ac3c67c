"""Start-up (issue 11): each command loads only what it needs, and the lazily built command tree is complete."""

import json
import subprocess
import sys

from typer.testing import CliRunner

from polstd_cli.main import COMMANDS, app

#: What ``polstd sets`` must not load: the ORM, the mapped classes, the other commands, the service, astropy.
NOT_FOR_A_LISTING = (
    "sqlalchemy.orm",
    "polstd.db.models",
    "polstd_cli.budget",
    "polstd_cli.honir",
    "polstd.web",
    "astropy",
    "alembic",
)


def test_sets_reads_the_catalog_without_the_orm(cli, ready_sqlite_url):
    # A saved budget makes the listing compare the set with it (the run and the fits are read with Core too).
    assert cli("budget", "fpm", "--band", "1", "-n", "2000", "--save").exit_code == 0
    in_process = json.loads(cli("sets", "--json").stdout)
    code = (
        "import json, sys\n"
        "from typer.testing import CliRunner\n"
        "from polstd_cli.main import app\n"
        f"result = CliRunner().invoke(app, ['--db', {ready_sqlite_url!r}, 'sets', '--json'])\n"
        "assert result.exit_code == 0, result.output\n"
        f"loaded = [m for m in {NOT_FOR_A_LISTING!r} if m in sys.modules]\n"
        "print(json.dumps({'loaded': loaded, 'sets': json.loads(result.stdout)}))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    answer = json.loads(run.stdout)
    assert answer["loaded"] == []
    assert answer["sets"] == in_process  # the same listing as a process that has loaded everything
    fpm = next(s for s in answer["sets"] if s["set"] == "fpm")
    assert fpm["changed_since_budget"]["run"] >= 1


def test_every_command_of_the_lazy_tree_is_listed_and_builds():
    result = CliRunner().invoke(app, ["--help"])
    assert result.exit_code == 0
    listed = [line.split()[0] for line in result.stdout.split("Commands:")[1].splitlines() if line.strip()]
    assert listed == list(COMMANDS)
    for name in COMMANDS:
        help_text = CliRunner().invoke(app, [name, "--help"])
        assert help_text.exit_code == 0, (name, help_text.output)
    # Sub-commands that other modules register on a sub-app are there too.
    ingest = CliRunner().invoke(app, ["ingest", "--help"]).stdout
    assert all(word in ingest for word in ("measurements", "catalog", "honir"))
    plan = CliRunner().invoke(app, ["plan", "--help"]).stdout
    assert all(word in plan for word in ("run", "list", "show", "conventions", "honir"))


#: What the read-only listings must not load: the ingest (its fits, the matcher) and astropy's coordinates
#: (which the ingest services import up front: their import leaves reference cycles that must not hold an
#: ingest's records); the planner, the budget and its configuration.
NOT_FOR_THE_LISTINGS = (
    "polstd.services.night_ingest",
    "polstd.polarimetry.star_fits",
    "astropy.coordinates",
    "polstd.services.plans",
    "polstd.budget.configuration",
    "polstd.services.budget_runs",
)


def test_the_night_plan_and_budget_listings_load_nothing_of_the_ingest_planner_or_budget(ready_sqlite_url):
    commands = (
        ["nights", "--json"],
        ["honir", "constants", "show"],
        ["plan", "list"],
        ["plan", "conventions"],
    )
    for command in commands:
        code = (
            "import json, sys\n"
            "from typer.testing import CliRunner\n"
            "from polstd_cli.main import app\n"
            f"result = CliRunner().invoke(app, ['--db', {ready_sqlite_url!r}, *{command!r}])\n"
            "assert result.exit_code == 0, result.output\n"
            f"print(json.dumps([m for m in {NOT_FOR_THE_LISTINGS!r} if m in sys.modules]))\n"
        )
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        assert json.loads(run.stdout.splitlines()[-1]) == [], command


def test_reading_a_star_loads_no_optimizer_and_no_budget(ready_sqlite_url):
    # polstd star (and the star page) compute the model at each measurement, but fit nothing and test no
    # epochs: scipy's optimizers and special functions, and the budget's PSF model, are for the fits and
    # budgets (0.5 s of imports).
    not_for_a_star = ("scipy.optimize", "scipy.special", "polstd.budget.configuration")
    code = (
        "import json, sys\n"
        "from typer.testing import CliRunner\n"
        "from polstd_cli.main import app\n"
        f"result = CliRunner().invoke(app, ['--db', {ready_sqlite_url!r}, 'star', 'HD 98143', '--json'])\n"
        "assert result.exit_code == 0, result.output\n"
        f"print(json.dumps([m for m in {not_for_a_star!r} if m in sys.modules]))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(run.stdout.splitlines()[-1]) == []
