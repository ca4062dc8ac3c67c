"""The LaTeX exports compile with pdflatex, in an article and in a two-column paper (``table*``), even for a
set whose name has LaTeX's special characters.  Skipped with the reason when pdflatex is not installed
(``.ci/run`` installs Debian's texlive-latex-base)."""

import shutil
import subprocess

import pytest
from helpers import set_create_args

PDFLATEX = shutil.which("pdflatex")
pytestmark = pytest.mark.skipif(
    PDFLATEX is None, reason="pdflatex is not installed (Debian: texlive-latex-base)"
)


def _compile(tmp_path, table_file, documentclass: str) -> subprocess.CompletedProcess:
    document = tmp_path / f"doc_{documentclass.replace(',', '_').replace('[', '').replace(']', '')}.tex"
    document.write_text(
        f"\\documentclass{documentclass}\n\\begin{{document}}\n\\input{{{table_file.name}}}\n"
        f"\\end{{document}}\n"
    )
    return subprocess.run(
        [PDFLATEX, "-interaction=nonstopmode", "-halt-on-error", document.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize("documentclass", ["{article}", "[twocolumn]{article}"])
def test_latex_exports_compile(cli, tmp_path, documentclass):
    created = cli(
        *set_create_args("fpm_alt&#1", "TYC 3963-164-1", ("TYC 3152-569-1", "Glass C")),
    )
    assert created.exit_code == 0, created.stderr
    assert (
        cli(
            "export",
            "table",
            str(tmp_path / "sets.tex"),
            "--set",
            "fpm",
            "--set",
            "nd",
            "--set",
            "fpm_alt&#1",
        ).exit_code
        == 0
    )
    for set_name in ("fpm", "fpm_alt&#1"):
        assert cli("budget", set_name, "--band", "1", "-n", "2000", "--save").exit_code == 0
    assert cli("export", "budget", "1", "2", "-o", str(tmp_path / "budget.tex")).exit_code == 0
    for table in ("sets.tex", "budget.tex"):
        run = _compile(tmp_path, tmp_path / table, documentclass)
        assert run.returncode == 0, run.stdout[-3000:]
        if documentclass == "[twocolumn]{article}":  # table*: the full width of a two-column paper
            assert "Overfull \\hbox" not in run.stdout, run.stdout[-2000:]
