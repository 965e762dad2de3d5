"""A column of one-line texts drawn by one artist: the class heatmap's row labels and counts.

A matplotlib ``Text`` per label costs ~0.45 ms of layout and bookkeeping beyond its glyphs, and
the heatmap has two per problem class met (220 at the paper's size). Each line here is placed as
a ``Text`` with the same alignment places it (its box as high as "lp" or the line, whichever
is taller) and handed to the renderer's ``draw_text``, so the pixels are a Text's.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from matplotlib.artist import Artist, allow_rasterization
from matplotlib.font_manager import FontProperties
from matplotlib.transforms import Bbox

Box = tuple[float, float, float, float]  # (x0, y0, x1, y1) in display pixels


class TextColumn(Artist):
    """``texts[k]`` at height ``ys[k]`` (in ``transform``'s y), its left or right end (``ha``)
    at ``x`` (in its x), its box's centre or bottom (``va``) at the height."""

    zorder = 3  # as Text's

    def __init__(self, texts: Sequence[str], ys: Sequence[float], x: float, transform: Any, *,
                 fontproperties: FontProperties, ha: str = "left", va: str = "center", color: str = "black",
                 gid: str | None = None) -> None:
        super().__init__()
        if ha not in ("left", "right") or va not in ("center", "bottom"):
            raise ValueError(f"TextColumn aligns left or right, centre or bottom, not {ha}/{va}")
        if len(texts) != len(ys):
            raise ValueError(f"TextColumn: {len(texts)} texts at {len(ys)} heights")
        self.texts = list(texts)
        self._ys, self._x = list(ys), x
        self._prop, self._ha, self._va, self._color = fontproperties, ha, va, color
        self.set_transform(transform)
        self.set_clip_on(False)  # labels beside the axes, as a Text's are
        self.set_gid(gid)

    def get_fontsize(self) -> float:
        return float(self._prop.get_size_in_points())

    def layout(self, renderer: Any) -> Iterator[tuple[str, Box, float]]:
        """Each text, its box and its baseline, in display pixels (y up), as Text lays out one
        line; one at a time, so that a text is drawn right after it was measured."""
        measure = renderer.get_text_width_height_descent
        _, lp_h, lp_d = measure("lp", self._prop, False)
        for s, (x, y) in zip(self.texts, self.get_transform().transform([(self._x, y) for y in self._ys])):
            w, h, d = measure(s, self._prop, False)
            h, d = max(h, lp_h), max(d, lp_d)
            bottom = y - h / 2 if self._va == "center" else y
            left = x - w if self._ha == "right" else x
            yield s, (left, bottom, left + w, bottom + h), bottom + d

    def get_window_extent(self, renderer: Any = None) -> Bbox:
        if renderer is None:
            renderer = self.get_figure(root=True)._get_renderer()  # type: ignore[union-attr]
        boxes = [b for _, b, _ in self.layout(renderer)]
        if not boxes:
            return Bbox.null()
        return Bbox.from_extents(min(b[0] for b in boxes), min(b[1] for b in boxes),
                                 max(b[2] for b in boxes), max(b[3] for b in boxes))

    @allow_rasterization
    def draw(self, renderer: Any) -> None:
        if not self.get_visible():
            return
        import matplotlib as mpl

        renderer.open_group("textcolumn", self.get_gid())
        gc = renderer.new_gc()
        gc.set_foreground(self._color)
        gc.set_antialiased(mpl.rcParams["text.antialiased"])
        gc.set_url(self.get_url())
        self._set_gc_clip(gc)  # type: ignore[attr-defined]
        height = renderer.get_canvas_width_height()[1]
        for s, (x0, _, _, _), baseline in self.layout(renderer):
            # As Text.draw: the left end and the baseline (flipped on a canvas whose y runs down).
            renderer.draw_text(gc, x0, height - baseline if renderer.flipy() else baseline, s, self._prop, 0,
                               ismath=False, mtext=None)
        gc.restore()
        renderer.close_group("textcolumn")
        self.stale = False
