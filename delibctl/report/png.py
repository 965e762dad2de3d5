"""An image's pixels as a PNG file, written here rather than by Pillow.

Pillow chooses a filter for every row by trying all five (adaptive filtering): for the report's
figures, mostly flat colour, that search was most of the time a figure's saving took, and it
bought nothing. Unfiltered rows and zlib at level 3 give files no larger in a third of the time
(measured on the 10^7 study's heatmap, 960 x 2617 RGBA: 134 -> 45 CPU-ms, 489 -> 481 KB). The
pixels are matplotlib's RGBA, lossless (a test decodes them). Dropping the alpha of an opaque
figure would make the files 8% smaller, but copying three bytes of every four cost as much as
it saved.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

SIGNATURE = b"\x89PNG\r\n\x1a\n"
LEVEL = 3  # zlib: level 1 is 6% faster and 6% larger, level 6 twice as slow for 2% less
RGBA = 6  # the PNG colour type: 8-bit red, green, blue and alpha
UNFILTERED = 0  # each row's filter byte


def png_bytes(rgba: np.ndarray, dpi: float, text: dict[str, str] | None = None) -> bytes:
    """A PNG of ``rgba`` (height x width x 4, uint8, the first row the top), its resolution
    ``dpi`` and ``text`` (keyword: value, Latin-1) in its header."""
    if rgba.ndim != 3 or rgba.shape[2] != 4 or rgba.dtype != np.uint8:
        raise ValueError(f"png_bytes takes height x width x 4 bytes, not {rgba.dtype} {rgba.shape}")
    height, width, _ = rgba.shape
    rows = np.empty((height, 1 + width * 4), np.uint8)
    rows[:, 0] = UNFILTERED
    rows[:, 1:] = rgba.reshape(height, -1)
    per_metre = int(dpi / 0.0254 + 0.5)
    chunks = [_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, RGBA, 0, 0, 0))]
    chunks += [_chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1"))
               for key, value in (text or {}).items()]
    chunks.append(_chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)))
    chunks.append(_chunk(b"IDAT", zlib.compress(rows.data, LEVEL)))
    chunks.append(_chunk(b"IEND", b""))
    return SIGNATURE + b"".join(chunks)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))
