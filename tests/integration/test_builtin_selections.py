"""The candidate workflow from a fresh catalog: the paper's samples are built-in selections (cvz, faint,
bright) usable wherever a saved selection is, and the stars a cut cannot decide (no Gaia data yet) can be
kept and are named as such, so that select and suggest do not dead-end before a Gaia cross-match."""

import json

from polstd.catalog.selection import BUILTIN_SELECTIONS


def test_a_fresh_catalog_keeps_its_undecided_stars_when_asked(cli):
    dropped = cli("select")
    assert dropped.exit_code == 0 and "0 candidates" in dropped.stdout
    assert "--unknown keep keeps those stars" in dropped.stdout  # the next step is named
    kept = json.loads(cli("select", "--unknown", "keep", "--json").stdout)
    assert kept["unknown"] == "keep" and len(kept["candidates"]) == 6
    assert all("gaia_g_max" in c["unknown_at"] for c in kept["candidates"])  # no Gaia: G unknown, and said
    by_cut = {step["cut"]: step for step in kept["funnel"]}
    assert by_cut["gaia_g_max"]["unknown"] == 6 and by_cut["gaia_g_max"]["remaining"] == 6
    assert cli("select", "--unknown", "maybe").exit_code == 1


def test_the_papers_samples_are_selections_by_name(cli):
    assert set(BUILTIN_SELECTIONS) == {"cvz", "faint", "bright"}
    result = cli(
        "set", "suggest", "--scenario", "fpm", "--band", "1", "--select", "cvz", "-n", "2000", "--json"
    )
    assert result.exit_code == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["selection"].startswith("built-in selection 'cvz' (Mizuki et al. 2026's cuts")
    assert report["suggestions"][0]["weak"] == "TYC 3963-164-1"
    unknown = cli("set", "suggest", "--scenario", "fpm", "--band", "1", "--select", "nope")
    assert unknown.exit_code == 1 and "built in: cvz, faint, bright" in unknown.stderr


def test_a_saved_selection_takes_precedence_over_a_built_in_name(cli, tmp_path):
    from astropy.table import Table

    built_in = tmp_path / "built_in.ecsv"
    assert cli("export", "catalog", str(built_in), "--select", "faint").exit_code == 0
    assert cli("select", "--class", "weak", "--unknown", "keep", "--save", "faint").exit_code == 0
    saved = tmp_path / "saved.ecsv"
    assert cli("export", "catalog", str(saved), "--select", "faint").exit_code == 0
    weak = {
        c["star"]
        for c in json.loads(cli("select", "--class", "weak", "--unknown", "keep", "--json").stdout)[
            "candidates"
        ]
    }
    assert set(Table.read(saved)["name"]) == weak != set(Table.read(built_in)["name"])


def test_visibility_takes_a_built_in_selection_too(cli):
    shown = json.loads(cli("visibility", "--select", "cvz", "--json").stdout)
    assert len(shown["stars"]) == 6  # the fresh catalog's six stars, their Gaia cuts undecided and kept
