"""Shared figure plumbing: new figures or the caller's axes, and saving."""

from __future__ import annotations

from pathlib import Path

from polstd.errors import InputError

#: Above this many series a legend goes outside the axes (or is replaced by a table).
MAX_LEGEND_INSIDE = 6


def figure_and_axes(ax, *, figsize: tuple[float, float], nrows: int = 1, sharex: bool = False):
    """The caller's axes (and their figure), or a new figure with ``nrows`` axes."""
    if ax is not None:
        axes = list(ax) if isinstance(ax, (list, tuple)) else [ax]
        if len(axes) != nrows:
            raise InputError(f"this figure draws on {nrows} axes, got {len(axes)}", field="ax")
        return axes[0].figure, axes
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(figure)
    if nrows > 1:
        return figure, list(figure.subplots(nrows, 1, sharex=sharex))
    return figure, [figure.add_subplot()]


def save_figure(figure, path: str | Path, dpi: int = 120) -> Path:
    """Write a figure whole or not at all; a path without a suffix gets ``.png``.  An existing regular file
    is replaced (a plot is a view, made again at will); anything else at the path is refused.  Returns the
    path written."""
    from polstd.io.atomic import write_with

    path = Path(path).expanduser()
    if not path.suffix:
        path = path.with_suffix(".png")
    fmt = path.suffix[1:].lower()

    def write(temporary: Path) -> None:
        try:
            figure.savefig(temporary, dpi=dpi, format=fmt)
        except ValueError as exc:  # an unknown format
            raise InputError(str(exc), file=str(path)) from None

    return write_with(path, write, overwrite=True)


def place_legend(axes, n_series: int, **kwargs) -> None:
    """A legend inside the axes for a few series, outside on the right for many."""
    if n_series > MAX_LEGEND_INSIDE:
        axes.legend(
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            fontsize="x-small",
            ncols=1 + n_series // 25,
            **kwargs,
        )
    else:
        axes.legend(fontsize="small", **kwargs)
