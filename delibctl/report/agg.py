"""matplotlib's Agg canvas, with one line of text laid out once instead of twice, or more.

Agg measures a line of text (FreeType loads and hints every glyph) and, drawing it, loads and
hints the same glyphs again into the same font object. The report's figures are mostly text
(the class heatmap alone has ~110 rows of labels), and loading glyphs was a third of their
drawing. Here a line drawn right after it was measured, in the same font, size and hinting,
with nothing else done to that font in between, is drawn from the glyphs the measuring left:
the font's state is the one the second load would have made, so the pixels are the same
(tests/test_report_figures.py compares every report figure with plain Agg's). A line measured or
drawn again (a figure measures many of its texts more than once, and draws the same tick labels
on every draw) is measured from the sizes kept and drawn from the bitmap kept from its first
drawing: FreeType lays out and renders the same glyphs of the same font the same way.
"""

from __future__ import annotations

from math import cos, radians, sin
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.font_manager import fontManager


class TextOnceRenderer(RendererAgg):
    """RendererAgg whose ``draw_text`` skips loading the glyphs its last measure loaded, and
    draws a line it has drawn before from the bitmap it kept."""

    def __init__(self, width: float, height: float, dpi: float) -> None:
        super().__init__(width, height, dpi)
        self._measured: tuple[tuple[Any, ...], Any] | None = None  # (line key, font) the font holding that line
        # Per line key: its (width, height, descent) and, per antialiasing, (bitmap, x, y offset, descent).
        self._lines: dict[tuple[Any, ...], tuple[tuple[float, float, float], dict[bool, Any]]] = {}
        self.reused = 0  # lines drawn without loading their glyphs again
        self._fonts: dict[int, tuple[Any, ...]] = {}  # per font properties (see _key), this drawing's

    def clear(self) -> None:
        """A new drawing begins: another renderer may have used the fonts since the last."""
        super().clear()
        self._measured = None
        self._fonts = {}  # the fonts known and the settings may have changed since

    def _key(self, s: str, prop: Any) -> tuple[Any, ...]:
        """What FreeType's layout of ``s`` depends on: the font files (get_font keeps one font
        object per files and factors), size, resolution and hinting."""
        # The part of the key a line's font properties decide, looked up once per drawing: the
        # heatmap asks for its 220 lines' keys twice each (measured, then drawn), in one font,
        # and finding the font files took a tenth of its text's time. By the properties' hash,
        # as matplotlib's own font lookup keeps them (equal properties hash equal).
        h = hash(prop)
        font = self._fonts.get(h)
        if font is None:
            rc = matplotlib.rcParams
            font = self._fonts[h] = (tuple(fontManager._find_fonts_by_props(prop)),  # type: ignore[attr-defined]
                                     prop.get_size_in_points(), self.dpi, get_hinting_flag(),
                                     rc["text.hinting_factor"], rc["text.kerning_factor"])
        return (s, *font)

    def _font_for(self, s: str, prop: Any, key: tuple[Any, ...]) -> Any:
        """The font with ``s`` set, as Agg's ``_prepare_font`` and ``set_text`` leave it."""
        font = self._prepare_font(prop)
        font.set_text(s, 0, flags=key[4])
        self._measured = key, font
        return font

    def _line(self, s: str, prop: Any, key: tuple[Any, ...]) -> tuple[tuple[float, float, float], dict[bool, Any]]:
        line = self._lines.get(key)
        if line is None:
            font = self._font_for(s, prop, key)
            w, h = font.get_width_height()  # of the unrotated string, in 1/64 pixels
            line = self._lines[key] = (w / 64.0, h / 64.0, font.get_descent() / 64.0), {}
        return line

    def get_text_width_height_descent(self, s: str, prop: Any, ismath: Any) -> tuple[float, float, float]:
        if ismath:  # mathtext and TeX use fonts of their own: whatever was set is forgotten
            self._measured = None
            return super().get_text_width_height_descent(s, prop, ismath)  # type: ignore[no-any-return]
        return self._line(s, prop, self._key(s, prop))[0]

    def draw_text(self, gc: Any, x: float, y: float, s: str, prop: Any, angle: float, ismath: Any = False,
                  mtext: Any = None) -> None:
        if ismath:
            self._measured = None
            super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
            return
        key, antialiased = self._key(s, prop), bool(gc.get_antialiased())
        loads = key not in self._lines  # never measured: measuring loads its glyphs, drawing uses them
        kept = self._line(s, prop, key)[1]
        drawn = kept.get(antialiased)
        if drawn is None:
            if self._measured is not None and self._measured[0] == key:  # its font still holds its glyphs
                font = self._measured[1]
            else:
                font, loads = self._font_for(s, prop, key), True
            # From here as RendererAgg.draw_text (matplotlib 3.10): angle 0 here, rotated in raster space.
            font.draw_glyphs_to_bitmap(antialiased=antialiased)
            xo, yo = font.get_bitmap_offset()
            drawn = kept[antialiased] = font.get_image(), xo / 64.0, yo / 64.0, font.get_descent() / 64.0
        self.reused += not loads
        image, xo, yo, d = drawn
        xd = d * sin(radians(angle))
        yd = d * cos(radians(angle))
        self._renderer.draw_text_image(image, round(x + xo + xd), round(y + yo + yd) + 1, angle, gc)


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
