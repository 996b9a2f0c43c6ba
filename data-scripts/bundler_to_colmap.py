#!/usr/bin/env python3
"""Bundler bundle file (.out) -> COLMAP model (thin shell over radsfm.datasets.bundler_model).

    python data-scripts/bundler_to_colmap.py BUNDLE_OUT OUTPUT_MODEL [--list list.txt]
        [--images DIR] [--image-size WxH] [--format bin|txt] [--info FILE.json]

One RADIAL camera per reconstructed Bundler camera, the axes flipped from Bundler's (-z looking,
y up) to COLMAP's, centred y-up pixels shifted to COLMAP pixels. Image names come from --list
(default: list.txt beside BUNDLE_OUT if present), else from the images of --images (default: the
folder images/ beside BUNDLE_OUT if present); image sizes from the image files, else --image-size,
else a size made up to hold every observation. OUTPUT_MODEL (a folder) must not exist.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

try:  # if radsfm is not importable, main() says so in one line
    from radsfm.datasets.bundler import bundler_model
    from radsfm.datasets.common import parse_size, run_converter
except ImportError as e:
    NO_RADSFM, parse_size, run_converter = str(e), None, None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle", metavar="BUNDLE_OUT")
    ap.add_argument("output", metavar="OUTPUT_MODEL")
    ap.add_argument("--list", default=None, help="Bundler list file naming the images")
    ap.add_argument("--images", default=None, help="folder of the images (names and sizes)")
    ap.add_argument(
        "--image-size", type=parse_size, default=None,
        help="W x H of images whose file is not found (default: made up)",
    )  # fmt: skip
    ap.add_argument("--format", choices=("bin", "txt"), default="bin", help="model files (bin)")
    ap.add_argument("--info", default=None, metavar="FILE", help="write the summary as JSON here")
    args = ap.parse_args(argv)

    if run_converter is None:
        print(
            f"error: cannot import radsfm ({NO_RADSFM}); install it with pip install -e .",
            file=sys.stderr,
        )
        return 1
    here = Path(args.bundle).parent
    image_list = args.list or (here / "list.txt" if (here / "list.txt").is_file() else None)
    image_dir = args.images or (here / "images" if (here / "images").is_dir() else None)
    if image_list is not None and args.images is None:
        image_dir = None  # names and sizes relative to the list file
    return run_converter(
        args.output,
        lambda: bundler_model(args.bundle, image_list, image_dir, args.image_size),
        summary,
        fmt=args.format,
        info_path=args.info,
    )


def summary(rec, info) -> str:
    err = info["reprojection_error"]
    unreg = info["unregistered_cameras"]
    return (
        f"{info['images']} images (names: {info['image_names']}; "
        f"{info['image_sizes_from_files']} sizes from files), {info['points3D']} points, "
        f"{info['observations']} observations; reprojection error mean "
        f"{float(err['mean'] if err.get('mean') is not None else 'nan'):.3f} px"
        + (f"; {len(unreg)} unregistered cameras left out" if unreg else "")
    )


if __name__ == "__main__":
    sys.exit(main())
