"""matplotlib's Agg canvas, with one line of text laid out once instead of twice.

Agg measures a line of text (FreeType loads and hints every glyph) and, drawing it, loads and
hints the same glyphs again into the same font object. The report's figures are mostly text
(the class heatmap alone has ~110 rows of labels), and loading glyphs was a third of their
drawing. Here a line drawn right after it was measured, in the same font, size and hinting,
with nothing else done to that font in between, is drawn from the glyphs the measuring left:
the font's state is the one the second load would have made, so the pixels are the same
(tests/test_report_figures.py compares every report figure with plain Agg's).
"""

from __future__ import annotations

from math import cos, radians, sin
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.font_manager import fontManager, get_font


def _font_of(prop: Any) -> Any:
    """The font object ``prop`` names, as ``_prepare_font`` finds it (without clearing it)."""
    return get_font(fontManager._find_fonts_by_props(prop))  # type: ignore[attr-defined]


class TextOnceRenderer(RendererAgg):
    """RendererAgg whose ``draw_text`` skips loading the glyphs its last measure loaded."""

    def __init__(self, width: float, height: float, dpi: float) -> None:
        super().__init__(width, height, dpi)
        self._measured: tuple[Any, ...] | None = None  # (font, text, size, dpi, flags) set last
        self.reused = 0  # lines drawn from the glyphs their measuring loaded

    def _font_for(self, s: str, prop: Any) -> Any:
        """The font with ``s`` set, as Agg's ``_prepare_font`` and ``set_text`` leave it."""
        font = self._prepare_font(prop)
        flags = get_hinting_flag()
        font.set_text(s, 0, flags=flags)
        self._measured = (font, s, prop.get_size_in_points(), self.dpi, flags)
        return font

    def get_text_width_height_descent(self, s: str, prop: Any, ismath: Any) -> tuple[float, float, float]:
        if ismath:  # mathtext and TeX use fonts of their own: whatever was set is forgotten
            self._measured = None
            return super().get_text_width_height_descent(s, prop, ismath)  # type: ignore[no-any-return]
        font = self._font_for(s, prop)
        w, h = font.get_width_height()  # of the unrotated string, in 1/64 pixels
        return w / 64.0, h / 64.0, font.get_descent() / 64.0

    def draw_text(self, gc: Any, x: float, y: float, s: str, prop: Any, angle: float, ismath: Any = False,
                  mtext: Any = None) -> None:
        measured, self._measured = self._measured, None
        if ismath:
            super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
            return
        wanted = (s, prop.get_size_in_points(), self.dpi, get_hinting_flag())
        if measured is not None and measured[1:] == wanted and measured[0] is _font_of(prop):
            font = measured[0]
            self.reused += 1
        else:
            font = self._font_for(s, prop)
            self._measured = None
        # From here as RendererAgg.draw_text (matplotlib 3.10): angle 0 here, rotated in raster space.
        font.draw_glyphs_to_bitmap(antialiased=gc.get_antialiased())
        d = font.get_descent() / 64.0
        xo, yo = font.get_bitmap_offset()
        xo /= 64.0
        yo /= 64.0
        xd = d * sin(radians(angle))
        yd = d * cos(radians(angle))
        self._renderer.draw_text_image(font, round(x + xo + xd), round(y + yo + yd) + 1, angle, gc)


class TextOnceCanvas(FigureCanvasAgg):
    """FigureCanvasAgg drawing with :class:`TextOnceRenderer`."""

    def get_renderer(self) -> RendererAgg:
        w, h = self.figure.bbox.size
        key = w, h, self.figure.dpi
        if self._lastKey != key:
            self.renderer = TextOnceRenderer(w, h, self.figure.dpi)
            self._lastKey = key  # type: ignore[assignment]
        return self.renderer


def report_canvas() -> type[FigureCanvasAgg]:
    """The canvas the report's figures are drawn on: :class:`TextOnceCanvas` under matplotlib
    3.10, whose ``draw_text`` it repeats; plain Agg under any other (pyproject allows 3.8-3.10,
    and a user may install 3.11 over it), so a changed ``draw_text`` is never copied wrongly."""
    return TextOnceCanvas if tuple(matplotlib.__version_info__[:2]) == (3, 10) else FigureCanvasAgg
