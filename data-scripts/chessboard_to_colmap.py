#!/usr/bin/env python3
"""Chessboard photos -> COLMAP model (thin shell over radsfm.datasets.chessboard_model).

    python data-scripts/chessboard_to_colmap.py IMAGE_DIR OUTPUT_MODEL [--pattern 8x6]
        [--square-size S] [--calibration fisheye|opencv|none] [--camera-model NAME]
        [--glob 'left*.png'] [--info FILE.json]

One 3D point per inner board corner (Z = 0, unit = square size), one image per photo where the board
was found, one shared camera and the board poses from an OpenCV calibration of all detections
(fisheye: OPENCV_FISHEYE). OUTPUT_MODEL (a folder, binary model) must not exist. Needs OpenCV
(pip install opencv-python-headless, or radsfm[data]).
"""

from __future__ import annotations

import argparse
import re
import sys

try:  # if radsfm is not importable, main() says so in one line
    from radsfm.datasets.chessboard import chessboard_model, write_and_verify
    from radsfm.datasets.common import run_converter
except ImportError as e:
    NO_RADSFM, run_converter = str(e), None


def parse_pattern(s: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", s)
    if not m:
        raise argparse.ArgumentTypeError(f"pattern must look like 8x6 (inner corners), got {s!r}")
    return int(m.group(1)), int(m.group(2))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("image_dir", metavar="IMAGE_DIR")
    ap.add_argument("output", metavar="OUTPUT_MODEL")
    ap.add_argument(
        "--pattern", type=parse_pattern, default=(8, 6), help="inner corners, e.g. 8x6 (default)"
    )
    ap.add_argument("--square-size", type=float, default=1.0, help="board unit (default 1)")
    ap.add_argument(
        "--calibration", choices=("fisheye", "opencv", "none"), default="fisheye",
        help="OpenCV calibration giving the camera and poses (default fisheye)",
    )  # fmt: skip
    ap.add_argument(
        "--camera-model",
        default=None,
        help="OPENCV_FISHEYE (fisheye), OPENCV or FULL_OPENCV (opencv), SIMPLE_PINHOLE or "
        "PINHOLE (none) [default: the first]",
    )
    ap.add_argument("--glob", default="*", help="photos of IMAGE_DIR to use (default all images)")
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
        lambda: chessboard_model(
            args.image_dir,
            args.pattern,
            args.square_size,
            calibration=args.calibration,
            camera_model=args.camera_model,
            glob=args.glob,
        ),
        summary,
        info_path=args.info,
        write=write_and_verify,  # binary, read back with pycolmap
    )


def summary(rec, info) -> str:
    missing = info["images_without_board"]
    return (
        f"{info['images_with_board']}/{info['images']} images with the "
        f"{info['pattern'][0]}x{info['pattern'][1]} board, {rec.num_points3D()} points, camera "
        f"{info['camera_model']} {', '.join(f'{v:.6g}' for v in info['camera_params'])}; "
        f"reprojection error RMS {info['reprojection_error_rms_px']:.3f} px"
        + (f"; board not found in {', '.join(missing)}" if missing else "")
    )


if __name__ == "__main__":
    sys.exit(main())
