"""What every report figure must satisfy, checked on its drawn artists (shared by the tests)."""

from __future__ import annotations

from matplotlib.legend import Legend
from matplotlib.text import Text

from delibctl.report.labels import overlaps

TOLERANCE = 0.5  # pixels: extents are floats, the canvas whole pixels


def extents(fig):
    """Draw ``fig`` and return its renderer (extents are valid only after a draw)."""
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def box(bbox) -> tuple[float, float, float, float]:
    return (bbox.x0, bbox.y0, bbox.x1, bbox.y1)


def assert_nothing_clipped(fig) -> None:
    """Everything drawn, texts, legends and tick labels included, lies inside the canvas."""
    renderer = extents(fig)
    tight = fig.get_tightbbox(renderer)  # inches: the union of what was drawn
    w, h = fig.get_size_inches()
    tol = TOLERANCE / fig.dpi
    if tight.x0 < -tol or tight.y0 < -tol or tight.x1 > w + tol or tight.y1 > h + tol:
        width, height = fig.bbox.width, fig.bbox.height
        out = [t.get_text() for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()
               and _outside(box(t.get_window_extent(renderer)), width, height)]
        raise AssertionError(f"drawn beyond the {w:g} x {h:g} in canvas ({tight}); texts: {out}")


def _outside(b, width: float, height: float) -> bool:
    return b[0] < -TOLERANCE or b[1] < -TOLERANCE or b[2] > width + TOLERANCE or b[3] > height + TOLERANCE


def legends(fig) -> list[Legend]:
    return list(fig.findobj(Legend))


def legend_labels(legend: Legend) -> list[str]:
    return [t.get_text() for t in legend.get_texts()]


def assert_legends_off_the_data(fig) -> None:
    """No legend lies on its axes' plotting area: all of it may hold data."""
    renderer = extents(fig)
    for legend in legends(fig):
        ax = legend.axes
        assert not overlaps(box(legend.get_window_extent(renderer)), box(ax.bbox)), legend_labels(legend)


def assert_disjoint(boxes: dict[str, tuple[float, float, float, float]]) -> None:
    names = list(boxes)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert not overlaps(boxes[a], boxes[b]), f"{a!r} overlaps {b!r}"


def text_box(t: Text, renderer) -> tuple[float, float, float, float]:
    """A text's own extent (an annotation's without its leader line)."""
    return box(Text.get_window_extent(t, renderer))
