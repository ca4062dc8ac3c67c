"""The README's path from a fresh catalog to a plan, run as a new user would, command by command, on the real
Heiles and Whittet files: no step dead-ends (issue 32). The commands are read from the README, so that the
test follows what the README says."""

import re
import shlex
import subprocess
import sys

import pytest
from helpers import REPO, shared_file

pytestmark = pytest.mark.slow  # two real catalogs and a suggestion over 5×10⁶ triplets: about a minute


def _readme_commands() -> list[list[str]]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = text.split("From a fresh catalog to a plan", 1)[1].split("```console", 1)[1].split("```", 1)[0]
    commands = []
    for line in block.strip().splitlines():
        line = re.sub(r"\s+#.*$", "", line.removeprefix("$ ").strip())
        for part in line.split("&&"):
            commands.append(shlex.split(part.strip()))
    return commands


def test_the_readmes_fresh_catalog_path_runs_to_a_plan(tmp_path):
    files = {
        "heiles2000.csv": shared_file("literature/heiles2000.csv"),
        "whittet1992.csv": shared_file("literature/whittet1992.csv"),
    }
    url = f"sqlite:///{tmp_path / 'fresh.sqlite'}"
    commands = _readme_commands()
    assert [c[:3] for c in commands][:2] == [["polstd", "ingest", "catalog"]] * 2 and commands[-1][:2] == [
        "polstd",
        "plan",
    ]
    for command in commands:
        args = [str(files.get(a, a)) for a in command[1:]]
        if args[:2] == ["set", "suggest"]:
            args += ["-n", "5000"]  # the README's default N, smaller: the same path
        done = subprocess.run(
            [sys.executable, "-m", "polstd_cli.main", "--db", url, *args],
            capture_output=True,
            text=True,
            timeout=900,
        )
        assert done.returncode == 0, (command, done.stderr)
        assert "Traceback" not in done.stderr
    assert "run it: polstd budget mine --band 1" in done.stdout
