"""PNG writing safe against pycolmap's interposed zlib (report.png, radsfm.ZLIB_INTERPOSED)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import radsfm
from radsfm.report.png import adler32, write_png_uncompressed

CHART = """
from radsfm.report.raster import Chart
chart = Chart("title", "x", "y")
chart.line([0, 1, 2, 3], [1, 3, 2, 4], (31, 119, 180), label="a")
chart.stairs([3, 5, 2], [0, 1, 2, 3], (214, 39, 40), label="b")
chart.save(OUT)
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from radsfm.report.plots import _savefig
fig = plt.figure(figsize=(4, 3), dpi=50)
plt.plot([0, 1, 2], [1, 0, 2])
_savefig(fig, OUT + ".mpl.png")
"""


@pytest.mark.parametrize("shape", [(1, 1, 3), (7, 5, 4), (300, 400, 3)])
def test_uncompressed_png_decodes_to_the_pixels(tmp_path, shape):
    """RGB and RGBA, one pixel and a buffer of several stored blocks (300 x 400 x 3 > 65,535
    bytes): Pillow's decoder reads back the exact pixels."""
    pixels = np.random.default_rng(0).integers(0, 256, size=shape, dtype=np.uint8)
    path = tmp_path / "a.png"
    write_png_uncompressed(path, pixels)
    with Image.open(path) as im:
        im.load()
        assert im.mode == ("RGB" if shape[2] == 3 else "RGBA")
        assert np.array_equal(np.asarray(im), pixels)
    raw_bytes = shape[0] * (1 + shape[1] * shape[2])
    assert path.stat().st_size > raw_bytes  # stored, not compressed


def test_adler32_is_zlibs():
    data = np.random.default_rng(1).integers(0, 256, 200_003, dtype=np.uint8).tobytes()
    for d in (b"", b"a", data, bytes(100_000) + b"\xff" * 70_000):
        assert adler32(d) == zlib.adler32(d)


def test_bad_pixels_are_refused(tmp_path):
    with pytest.raises(ValueError, match="uint8"):
        write_png_uncompressed(tmp_path / "a.png", np.zeros((4, 4)))


def _site_dir(module) -> str:
    return str(Path(module.__file__).resolve().parent.parent)


def test_pycolmap_imported_first_gives_a_warning_and_uncompressed_pngs(tmp_path):
    """A script that loads pycolmap before zlib (python -S: no .pth file imports zlib first; the
    site folders are processed after pycolmap) gets radsfm.ZLIB_INTERPOSED, a RuntimeWarning,
    and charts written without zlib, pixel for pixel the chart this process writes."""
    import pycolmap

    out = tmp_path / "interposed.png"
    script = (
        textwrap.dedent(
            f"""
        import sys
        import pycolmap
        import site
        site.main()  # the .pth files (the editable install's finder) after pycolmap
        import radsfm
        assert radsfm.ZLIB_INTERPOSED
        OUT = {str(out)!r}
        """
        )
        + CHART
    )
    env = dict(os.environ, PYTHONPATH=_site_dir(pycolmap))
    proc = subprocess.run([sys.executable, "-S", "-c", script], env=env, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "pycolmap was imported before radsfm" in proc.stderr
    assert not radsfm.ZLIB_INTERPOSED  # the tests' conftest imports zlib first
    here = tmp_path / "here.png"
    exec(CHART, {"OUT": str(here)})
    with Image.open(out) as a, Image.open(here) as b:
        assert a.size == b.size
        assert np.array_equal(np.asarray(a.convert("RGB")), np.asarray(b.convert("RGB")))
    assert out.stat().st_size > 3 * a.size[0] * a.size[1] > here.stat().st_size
    # the matplotlib figure (report.plots): the same size as savefig's, uncompressed
    mpl_out, mpl_here = Path(f"{out}.mpl.png"), Path(f"{here}.mpl.png")
    with Image.open(mpl_out) as a, Image.open(mpl_here) as b:
        assert a.size == b.size == (200, 150)
    assert mpl_out.stat().st_size > 3 * 200 * 150 > mpl_here.stat().st_size


def test_radsfm_imported_first_is_not_flagged():
    proc = subprocess.run(
        [sys.executable, "-c", "import radsfm, pycolmap; print(radsfm.ZLIB_INTERPOSED)"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"
    assert "pycolmap was imported" not in proc.stderr
