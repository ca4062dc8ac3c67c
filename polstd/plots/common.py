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


def layout_problems(figure) -> list[str]:
    """What a reader would see wrong in a figure as drawn at its size: anything drawn beyond the figure's
    edge (clipped when saved), a text inside an axes that crosses its frame, a legend over a bar or a text.

    Parameters
    ----------
    figure
        A matplotlib figure (drawn here).

    Returns
    -------
    list of str
        One line per problem; empty when the figure reads cleanly.
    """
    if not hasattr(figure.canvas, "get_renderer"):  # a figure made without a canvas that renders
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        FigureCanvasAgg(figure)
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    problems = []
    drawn, edge = figure.get_tightbbox(renderer), figure.bbox_inches
    if (
        drawn.x0 < edge.x0 - 0.01
        or drawn.y0 < edge.y0 - 0.01
        or drawn.x1 > edge.x1 + 0.01
        or drawn.y1 > edge.y1 + 0.01
    ):
        problems.append(f"drawn beyond the figure's edge: {drawn.bounds} outside {edge.bounds} (inches)")
    for axes in figure.axes:
        frame = axes.get_window_extent(renderer)
        texts = [t for t in axes.texts if t.get_visible() and t.get_text().strip()]
        for text in texts:
            box = text.get_window_extent(renderer)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
            if box.overlaps(frame) and not inside:
                problems.append(f"text {text.get_text().strip()!r} crosses the frame of {axes.get_title()!r}")
        title = axes.title
        if title.get_text().strip():
            labels = [
                t for t in (*axes.get_xticklabels(), *axes.get_yticklabels(), *texts) if t.get_text().strip()
            ]
            heading = title.get_window_extent(renderer)
            hit = [
                t.get_text()
                for t in labels
                if t.get_visible() and _overlap(heading, t.get_window_extent(renderer))
            ]
            if hit:
                problems.append(f"the title {title.get_text()!r} runs into {', '.join(map(repr, hit))}")
        legend = axes.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        bars = [bar for container in axes.containers for bar in getattr(container, "patches", ())]
        covered = [b for b in bars if b.get_visible() and _overlap(box, b.get_window_extent(renderer))]
        covered += [t for t in texts if _overlap(box, t.get_window_extent(renderer))]
        if covered:
            problems.append(f"the legend of {axes.get_title()!r} covers {len(covered)} bar(s) or text(s)")
    return problems


def _overlap(a, b) -> bool:
    """Whether two boxes share an area (touching edges do not)."""
    return min(a.x1, b.x1) - max(a.x0, b.x0) > 0.5 and min(a.y1, b.y1) - max(a.y0, b.y0) > 0.5
