"""Every figure polstd draws, at its default size, reads cleanly: nothing drawn beyond the figure's edge,
no text across an axes frame, no legend over a bar or a text (polstd.plots.common.layout_problems, which
measures the drawn artists' extents with matplotlib's renderer)."""

import pytest
from honir_generator import glass_c_night

import polstd
from polstd.db import UnitOfWork
from polstd.plots import candidates_sky_figure
from polstd.plots.common import layout_problems
from polstd.services.night_ingest import ingest_night
from polstd.services.star_listing import catalog_snapshot


@pytest.fixture
def catalog(ready_sqlite_url, tmp_path):
    """A ready catalog with a HONIR night of Glass C (so that its figure has measurements and a fit)."""
    with polstd.Catalog(ready_sqlite_url) as cat:
        ingest_night(UnitOfWork(cat._engine), glass_c_night(tmp_path))
        yield cat


def test_the_checker_sees_a_legend_over_the_bars_and_a_label_across_the_frame():
    from matplotlib.figure import Figure

    figure = Figure(figsize=(4, 3), layout="constrained")
    axes = figure.add_subplot()
    axes.barh([0, 1, 2], [3, 3, 3], label="bars")
    axes.legend(loc="upper right")
    axes.text(2.9, 1, "  a label that runs past the frame")
    problems = layout_problems(figure)
    assert any("legend" in p for p in problems) and any("crosses the frame" in p for p in problems)


@pytest.mark.parametrize(
    "options",
    [dict(geometry="common"), dict(), dict(target_pa_deg="all", n=500)],
    ids=["heavy-tailed (not converged)", "per member", "a grid of targets"],
)
def test_budget_figures(catalog, options):
    result = catalog.budget("nd", band=1, **{"n": 5000, **options})
    assert layout_problems(result.plot()) == []


def test_star_visibility_and_sky_figures(catalog):
    star = catalog.star("Glass C")  # measured in V, R, I: its fit, the band predictions and their labels
    assert layout_problems(star.plot()) == []
    for observatory in ("roman", "honir"):
        figure = catalog.visibility(["Glass C", "HD 98143"], observatory).plot()
        assert layout_problems(figure) == []
    never = catalog.visibility(["Glass C"], "honir").plot()  # Dec −77°: never up from Japan
    assert never.axes[0].get_ylim()[0] == 0.0  # no negative hours on the axis
    uow = UnitOfWork(catalog._engine)
    with uow:
        stars = catalog_snapshot(uow, None).stars("4")
    for frame in ("icrs", "galactic"):
        figure = candidates_sky_figure(stars, frame=frame)
        assert layout_problems(figure) == [] and "Band 4 prediction" in figure.axes[0].get_title()


def test_the_api_examples_figure(ready_sqlite_url, monkeypatch, tmp_path):
    import runpy
    import sys

    from helpers import REPO

    monkeypatch.setenv("POLSTD_DB", ready_sqlite_url)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setattr(
        sys, "argv", ["api_quickstart.py", str(tmp_path / "api.json"), str(tmp_path / "b.png")]
    )
    example = runpy.run_path(str(REPO / "docs" / "examples" / "api_quickstart.py"), run_name="__main__")
    assert layout_problems(example["fig"]) == []  # its term labels clipped at (7, 4) without a layout
