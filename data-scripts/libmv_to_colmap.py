#!/usr/bin/env python3
"""libmv / Blender binary problem -> COLMAP model (thin shell over radsfm.datasets.libmv_model).

    python data-scripts/libmv_to_colmap.py PROBLEM_BIN OUTPUT_MODEL [--image-size WxH]
        [--format bin|txt] [--info FILE.json]

One shared camera (RADIAL, or OPENCV / FULL_OPENCV when p1, p2, k3 are set) of size (2 cx, 2 cy)
unless --image-size is given; poses (OpenCV axes, the same as COLMAP's) and pixel markers copied.
OUTPUT_MODEL (a folder) must not exist; it is written atomically.
"""

from __future__ import annotations

import argparse
import sys

try:  # if radsfm is not importable, main() says so in one line
    from radsfm.datasets.common import parse_size, run_converter
    from radsfm.datasets.libmv import libmv_model
except ImportError as e:
    NO_RADSFM, parse_size, run_converter = str(e), None, None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("problem", metavar="PROBLEM_BIN")
    ap.add_argument("output", metavar="OUTPUT_MODEL")
    ap.add_argument("--image-size", type=parse_size, default=None, help="W x H (default 2cx x 2cy)")
    ap.add_argument("--format", choices=("bin", "txt"), default="bin", help="model files (bin)")
    ap.add_argument("--info", default=None, metavar="FILE", help="write the summary as JSON here")
    args = ap.parse_args(argv)

    if run_converter is None:
        print(
            f"error: cannot import radsfm ({NO_RADSFM}); install it with pip install -e .",
            file=sys.stderr,
        )
        return 1
    return run_converter(
        args.output,
        lambda: libmv_model(args.problem, args.image_size),
        summary,
        fmt=args.format,
        info_path=args.info,
    )


def summary(rec, info) -> str:
    err = info["reprojection_error"]
    return (
        f"{info['images']} images, camera {info['camera_models'][0]} "
        f"{info['width']}x{info['height']}, {info['points3D']} points, {info['observations']} "
        f"observations ({info['markers_dropped']} markers dropped); reprojection error mean "
        f"{float(err['mean'] if err.get('mean') is not None else 'nan'):.3f} px"
    )


if __name__ == "__main__":
    sys.exit(main())
