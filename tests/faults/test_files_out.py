"""Files out: written whole or not at all, never over something that is not a regular file, rejected rows
beside the input and gone when the ingest fails, names printed as data (never as terminal markup)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import table_contents, tmpfs

from polstd.db import UnitOfWork
from polstd.services.catalog_ingest import ingest_catalog

CATALOG = (
    "Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\n"
    "HD 1,10.0,-60.0,2.0,0.1,30,1,V,2001A\n"
    "HD 2,11.0,-61.0,1.0,0.1,30,1,Q,2001A\n"  # no such filter: rejected with --skip-bad
)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".partial"))


@pytest.mark.parametrize("fmt", ["votable", "parquet", "ecsv"])
def test_exports_never_replace_what_is_not_a_regular_file(cli, tmp_path, fmt):
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    link = tmp_path / f"link.{fmt}"
    link.symlink_to(precious)
    fifo = tmp_path / f"pipe.{fmt}"
    os.mkfifo(fifo)
    for target in (link, fifo, tmp_path):
        result = cli("export", "catalog", str(target), "--format", fmt, "--overwrite")
        assert result.exit_code == 1 and "is not a regular file" in result.output
    assert link.is_symlink() and precious.read_text() == "keep me" and fifo.is_fifo()
    assert _leftovers(tmp_path) == []


def test_an_existing_export_needs_overwrite_and_is_replaced_whole(cli, tmp_path):
    target = tmp_path / "catalog.parquet"
    target.write_text("previous")
    refused = cli("export", "catalog", str(target), "--format", "parquet")
    assert refused.exit_code == 1 and "--overwrite" in refused.output and target.read_text() == "previous"
    assert cli("export", "catalog", str(target), "--format", "parquet", "--overwrite").exit_code == 0
    assert target.read_bytes()[:4] == b"PAR1" and _leftovers(tmp_path) == []


def _fill(path: Path) -> None:
    with open(path, "wb", buffering=0) as handle:  # unbuffered: nothing left to flush at close
        try:
            while True:
                handle.write(b"x" * 512)
        except OSError:
            pass


def test_a_full_disk_leaves_the_previous_file_and_no_partial_one(cli, tmp_path):
    with tmpfs(tmp_path / "small", size="8m") as small:
        target = small / "catalog.ecsv"
        target.write_text("previous export\n")
        _fill(small / "filler")
        result = cli("export", "catalog", str(target), "--format", "ecsv", "--overwrite")
        assert result.exit_code == 1 and result.output.endswith("cannot write: the disk is full\n")
        assert "Traceback" not in result.output
        assert target.read_text() == "previous export\n" and _leftovers(small) == []
        backup = small / "backup.sqlite"
        failed = cli("db", "backup", str(backup))
        assert failed.exit_code == 1 and not backup.exists() and _leftovers(small) == []
        assert "cannot write the backup" in failed.output and "Traceback" not in failed.output
        assert not any(p.name.endswith("-journal") for p in small.iterdir())
        (small / "filler").unlink()
        target.unlink()
        assert cli("db", "backup", str(backup)).exit_code == 0  # the same command, once there is room
        assert backup.stat().st_size > 0


@pytest.mark.parametrize(
    "args, words",
    [
        (("db", "backup", "{ro}/backup.sqlite"), "backup.sqlite: cannot write: Read-only file system"),
        (("export", "catalog", "{ro}/catalog.ecsv"), "catalog.ecsv: cannot write: Read-only file system"),
        (("budget", "fpm", "--band", "1", "-n", "1000", "--plot", "/proc/budget.png"), "cannot write"),
        (
            ("budget", "fpm", "--band", "1", "-n", "1000", "--plot", "{missing}/x.png"),
            "its folder does not exist",
        ),
    ],
    ids=["backup to a read-only file system", "export there", "a plot into /proc", "a plot into no folder"],
)
def test_an_unwritable_output_is_one_line_and_changes_nothing(cli, tmp_path, args, words):
    from polstd.db import make_engine

    with tmpfs(tmp_path / "ro", size="1m") as ro:
        subprocess.run(["mount", "-o", "remount,ro", str(ro)], check=True)
        engine = make_engine(cli.url)
        before = table_contents(engine)
        result = cli(*(a.format(ro=ro, missing=tmp_path / "missing") for a in args))
        assert result.exit_code == 1 and "Traceback" not in result.output
        assert result.output.count("\n") == 1 and words in result.output, result.output
        assert table_contents(engine) == before and not (tmp_path / "missing").exists()
        engine.dispose()


def test_a_write_over_the_file_size_limit_is_one_line(cli, tmp_path):
    import resource

    target = tmp_path / "catalog.ecsv"
    script = (
        "import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (2048, 2048)); "
        "from polstd_cli.main import main; sys.argv[0] = 'polstd'; main()"
    )
    big_enough = resource.getrlimit(resource.RLIMIT_FSIZE)
    assert big_enough[0] == resource.RLIM_INFINITY or big_enough[0] > 2048
    # The limit is the whole process's: the catalog's WAL files are written under it too, so the command meets
    # it either there or in the export; either way it must say so in one line and write nothing.
    result = subprocess.run(
        [sys.executable, "-c", script, "--db", cli.url, "export", "catalog", str(target)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and (
        "size limit" in result.stderr or "file-size limit" in result.stderr
    )
    assert not target.exists()


def test_a_killed_writer_s_temporary_file_is_removed_by_the_next_write(cli, tmp_path):
    dead = subprocess.Popen(["true"])  # a pid that is no longer running
    dead.wait()
    target = tmp_path / "catalog.ecsv"
    abandoned = tmp_path / f".catalog.ecsv.{dead.pid}.x1y2.partial"
    in_use = tmp_path / f".catalog.ecsv.{os.getpid()}.z3.partial"  # a live writer's: left alone
    abandoned.write_text("half an export")
    in_use.write_text("being written")
    assert cli("export", "catalog", str(target), "--format", "ecsv").exit_code == 0
    assert not abandoned.exists() and in_use.exists() and target.is_file()


def test_plot_without_a_suffix_writes_png_and_says_so(cli, tmp_path):
    result = cli("star", "HD 98143", "--plot", str(tmp_path / "out"))
    assert result.exit_code == 0, result.output
    written = tmp_path / "out.png"
    assert written.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"plot written to {written}" in result.output


def test_rejected_rows_are_written_beside_the_input(cli, tmp_path):
    source = tmp_path / "data" / "survey.csv"
    source.parent.mkdir()
    source.write_text(CATALOG)
    result = cli("ingest", "catalog", "table", str(source), "--skip-bad", "--p-unit", "percent")
    assert result.exit_code == 0, result.output
    rejected = source.with_name("survey.rejected.csv")
    assert "unknown filter 'Q'" in rejected.read_text() and str(rejected) in result.output


def test_rejected_rows_vanish_with_an_interrupted_ingest(ready_engine, tmp_path):
    source = tmp_path / "survey.csv"
    source.write_text(CATALOG)
    before = table_contents(ready_engine)

    def interrupt(stage, done, total):  # the user presses Ctrl-C during the refit
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ingest_catalog(
            UnitOfWork(ready_engine),
            "table",
            str(source),
            skip_bad=True,
            p_unit="percent",
            progress=interrupt,
        )
    assert not source.with_name("survey.rejected.csv").exists()
    assert table_contents(ready_engine) == before


def test_names_are_printed_as_typed_never_as_markup(cli, tmp_path):
    source = tmp_path / "evil.csv"
    source.write_text(
        "Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\n"
        "Evil[/bold] star,10.0,-60.0,2.0,0.1,30,1,V,2001A\n"
        "[link=https://example.org]Link[/link],12.0,-62.0,2.0,0.1,30,1,V,2001A\n"
    )
    ingested = cli("ingest", "catalog", "table", str(source), "--p-unit", "percent", "--source", "[red]x")
    assert ingested.exit_code == 0, ingested.output
    for name in ("Evil[/bold] star", "[link=https://example.org]Link[/link]"):
        shown = cli("star", name)
        assert shown.exit_code == 0, shown.output
        assert name in shown.output and "\x1b]8;" not in shown.output  # no OSC 8 hyperlink
