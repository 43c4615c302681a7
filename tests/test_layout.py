"""report.layout.set_margins: margins and gaps in inches, every label inside the figure."""

import itertools

import numpy as np
import pytest

pytest.importorskip("matplotlib")


def _figure(rows, size, **margins):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from orchardnav.report.layout import set_margins

    fig, axes = plt.subplots(rows, 1, figsize=size, sharex=True, squeeze=False)
    t = np.linspace(0.0, 480.0, 500)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(t, 0.15 * np.sin(t / (7.0 + i)) - 0.075)
        ax.set_ylabel("heading error e_theta [rad]")
    axes[0, 0].set_title("vineyard: errors against the true pose over distance, trial 0")
    axes[-1, 0].set_xlabel("distance along the path s [m]")
    set_margins(fig, **margins)
    return fig, axes[:, 0]


@pytest.mark.parametrize("rows", [1, 2, 3])
def test_margins_and_gaps_are_the_inches_asked_for(rows):
    import matplotlib.pyplot as plt

    fig, axes = _figure(rows, (12.0, 2.5 * rows + 1.0), left=0.9, bottom=0.55, hgap=0.2)
    w, h = fig.get_size_inches()
    pos = [ax.get_position() for ax in axes]
    assert pos[0].x0 * w == pytest.approx(0.9) and pos[-1].y0 * h == pytest.approx(0.55)
    assert (1.0 - pos[0].x1) * w == pytest.approx(0.2)
    assert (1.0 - pos[0].y1) * h == pytest.approx(0.4)
    for upper, lower in itertools.pairwise(pos):
        assert (upper.y0 - lower.y1) * h == pytest.approx(0.2)
        assert upper.height == pytest.approx(lower.height)
    plt.close(fig)


def test_titles_labels_and_tick_labels_stay_inside_the_figure():
    """What is drawn (the axes' tight boxes: tick labels, axis labels, titles) lies
    inside the canvas, with room to spare at the left (the widest labels)."""
    import matplotlib.pyplot as plt

    fig, axes = _figure(2, (11.0, 6.0))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    for ax in axes:
        e = ax.get_tightbbox(renderer)
        assert box.x0 + 5 <= e.x0 and e.x1 <= box.x1 and box.y0 <= e.y0 and e.y1 <= box.y1
    plt.close(fig)


@pytest.mark.parametrize("size", [8, 10])
def test_text_width_is_the_drawn_width_of_the_widest_label(size):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from orchardnav.report.layout import text_width

    names = ["paper", "proposed+slip+imu", "baseline"]
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.barh(range(3), [1.0, 2.0, 3.0])
    ax.set_yticks(range(3), names, fontsize=size)
    w = text_width(fig, names, size)
    fig.canvas.draw()
    drawn = max(t.get_window_extent().width for t in ax.get_yticklabels()) / fig.dpi
    assert w == pytest.approx(drawn, abs=0.02)  # within 1.4 pt: the same font metrics
    assert w > text_width(fig, ["paper"], size) > 0.0
    assert text_width(fig, [], size) == 0.0
    plt.close(fig)
