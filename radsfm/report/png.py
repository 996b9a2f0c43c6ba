"""PNG files of the reports, safe in a process whose zlib is broken by pycolmap.

pycolmap's extension links zlib statically and exports part of its symbols (``deflate``,
``deflateInit2_``, ... but not all: ``deflateEnd`` is not among them). Once it is loaded, a system
libz loaded *after* it binds its internal calls to pycolmap's copy, so a later compression mixes
the two implementations and corrupts the heap (``free(): invalid pointer`` in ``deflateEnd``;
Python's ``zlib.compress``, Pillow's PNG encoder, ``gzip``). ``radsfm/__init__`` imports Python's
zlib first (the system libz is bound at load time, before pycolmap), which covers every radsfm
command; a script that imported pycolmap first is flagged there (``radsfm.ZLIB_INTERPOSED``) and
its PNGs are written here without zlib's compressor: stored (uncompressed) deflate blocks (RFC
1950 / 1951) with the Adler-32 computed in this module. The files are larger (~3 bytes per pixel)
and open everywhere.
"""

from __future__ import annotations

import binascii
import struct
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["save_figure_png", "save_png", "write_png_uncompressed"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_MAX_STORED = 65535  # bytes per stored deflate block (RFC 1951, 3.2.4)
_ADLER_MOD = 65521


def adler32(data: bytes) -> int:
    """Adler-32 (RFC 1950, 9): a = 1 + sum d_i, b = sum_i (n - i) d_i + n, both mod 65521, by
    exact integer sums in numpy (int64 holds n^2 * 255 for n < 10^8)."""
    d = np.frombuffer(data, np.uint8).astype(np.int64)
    n = len(d)
    a = (1 + int(d.sum())) % _ADLER_MOD
    b = (n + int(np.dot(np.arange(n, 0, -1, dtype=np.int64), d))) % _ADLER_MOD
    return (b << 16) | a


def _chunk(kind: bytes, payload: bytes) -> bytes:
    # binascii.crc32 is stateless (no allocation): correct whichever zlib's crc32 it binds to.
    crc = binascii.crc32(kind + payload)
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", crc)


def write_png_uncompressed(path: Path, pixels: np.ndarray) -> None:
    """A PNG of ``pixels`` (H, W, 3) RGB or (H, W, 4) RGBA uint8, without zlib: filter type 0 per
    row, the zlib stream of stored deflate blocks (CMF 0x78, FLG 0x01, no compression)."""
    pixels = np.ascontiguousarray(pixels, np.uint8)
    if pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
        raise ValueError("pixels must be (H, W, 3) or (H, W, 4) uint8")
    h, w, channels = pixels.shape
    rows = np.concatenate([np.zeros((h, 1), np.uint8), pixels.reshape(h, w * channels)], axis=1)
    raw = rows.tobytes()
    blocks = [b"\x78\x01"]
    for start in range(0, max(len(raw), 1), _MAX_STORED):
        part = raw[start : start + _MAX_STORED]
        final = start + _MAX_STORED >= len(raw)
        blocks.append(struct.pack("<BHH", 1 if final else 0, len(part), len(part) ^ 0xFFFF) + part)
    blocks.append(struct.pack(">I", adler32(raw)))
    colour_type = 2 if channels == 3 else 6
    header = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)
    out = (
        _SIGNATURE
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", b"".join(blocks))
        + _chunk(b"IEND", b"")
    )
    Path(path).write_bytes(out)


def _interposed() -> bool:
    import radsfm

    return bool(getattr(radsfm, "ZLIB_INTERPOSED", False))


def save_png(image: Any, path: Path) -> None:
    """Saves a Pillow image as PNG: by Pillow at zlib level 1 (fast, a little larger than the
    default), or uncompressed when pycolmap's zlib is interposed (module docstring)."""
    if _interposed():
        mode = "RGBA" if "A" in image.mode else "RGB"
        write_png_uncompressed(path, np.asarray(image.convert(mode)))
    else:
        image.save(path, compress_level=1)


def save_figure_png(fig: Any, path: Path) -> None:
    """The same for a matplotlib figure (its Agg canvas), at the figure's own dpi."""
    if _interposed():
        fig.canvas.draw()
        write_png_uncompressed(path, np.asarray(fig.canvas.buffer_rgba()))
    else:
        fig.savefig(path, pil_kwargs={"compress_level": 1})
