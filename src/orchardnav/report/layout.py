"""Fixed figure margins in inches: what ``tight_layout`` gives the time-series and path
figures (one-line titles and axis labels, numeric tick labels) without its extra pass
over every text, which cost 0.05-0.15 s a figure, a third of drawing them (docs/speed.md).
Where tick labels are names (methods on a box plot or a bar chart), :func:`text_width`
measures the widest one for its margin (the font's metrics, nothing drawn)."""

from __future__ import annotations

from typing import Any

#: font size [pt] of every legend in the report figures (readable at the report's 90 dpi)
LEGEND_PT = 8


def set_margins(
    fig: Any,
    *,
    left: float = 0.9,
    right: float = 0.2,
    bottom: float = 0.55,
    top: float = 0.4,
    hgap: float = 0.15,
    wgap: float = 0.6,
) -> None:
    """Margins of ``fig`` [in]: to the axes' left, right, bottom and top edges, and the
    gaps between rows and columns of its subplot grid."""
    w, h = fig.get_size_inches()
    rows = cols = 1
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        if spec is not None:
            grid = spec.get_gridspec()
            rows, cols = max(rows, grid.nrows), max(cols, grid.ncols)
    box_w, box_h = w - left - right, h - bottom - top
    ax_w = (box_w - (cols - 1) * wgap) / cols
    ax_h = (box_h - (rows - 1) * hgap) / rows
    fig.subplots_adjust(
        left=left / w, right=1.0 - right / w, bottom=bottom / h, top=1.0 - top / h,
        wspace=wgap / ax_w, hspace=hgap / ax_h,
    )  # fmt: skip


def text_width(fig: Any, texts: Any, fontsize: float | str | None = None) -> float:
    """Width [in] of the widest of ``texts`` in the font of ``fig`` (an Agg figure) at
    ``fontsize`` (points, a size name such as "small", or None: the default), from the
    font's metrics: what ``tight_layout`` would measure, without drawing the figure (0
    for no texts)."""
    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    prop = FontProperties(size=fontsize)
    widths = [renderer.get_text_width_height_descent(str(t), prop, ismath=False)[0] for t in texts]
    return max(widths, default=0.0) / fig.dpi


def plain_log_ticks(axis: Any) -> None:
    """Tick labels of a log-scale ``axis`` (``ax.xaxis``, ``ax.yaxis``) as plain numbers
    ("0.02", "0.1"), on the ticks matplotlib labels. Its default labels ("10^-2" as
    mathtext) build matplotlib's mathtext parser, 0.3-0.4 s once per process, a sixth of
    the default run's figures (docs/speed.md)."""
    from matplotlib import ticker

    class _Plain(ticker.LogFormatter):
        def __call__(self, x: float, pos: Any = None) -> str:
            return f"{x:g}" if super().__call__(x, pos) else ""

    axis.set_major_formatter(_Plain())
    axis.set_minor_formatter(_Plain(labelOnlyBase=False))  # as LogScale sets its own


__all__ = ["LEGEND_PT", "plain_log_ticks", "set_margins", "text_width"]
