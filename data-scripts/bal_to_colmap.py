#!/usr/bin/env python3
"""BAL text problem -> COLMAP model (thin shell over radsfm.datasets.bal_model).

    python data-scripts/bal_to_colmap.py PROBLEM OUTPUT_MODEL [--image-size WxH]
        [--principal-point center|zero] [--format bin|txt] [--info FILE.json]

PROBLEM is a BAL text file (plain, .bz2, .xz or .gz). One RADIAL camera per BAL camera, the axes
flipped from BAL's (-z looking, y up) to COLMAP's, centred y-up pixels shifted to COLMAP pixels
with the principal point at (W/2, H/2); without --image-size the size is made up to hold every
observation. OUTPUT_MODEL (a folder) must not exist; it is written atomically.
"""

from __future__ import annotations

import argparse
import sys

try:  # if radsfm is not importable, main() says so in one line
    from radsfm.datasets.bal import bal_model
    from radsfm.datasets.common import parse_size, run_converter
except ImportError as e:
    NO_RADSFM, parse_size, run_converter = str(e), None, None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("problem", metavar="PROBLEM")
    ap.add_argument("output", metavar="OUTPUT_MODEL")
    ap.add_argument("--image-size", type=parse_size, default=None, help="W x H (default: made up)")
    ap.add_argument(
        "--principal-point", choices=("center", "zero"), default="center",
        help="(W/2, H/2) (default) or (0, 0): BAL's centred pixels, y flipped",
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
    return run_converter(
        args.output,
        lambda: bal_model(args.problem, args.image_size, args.principal_point),
        summary,
        fmt=args.format,
        info_path=args.info,
    )


def summary(rec, info) -> str:
    err = info["reprojection_error"]
    return (
        f"{info['images']} images ({info['width']}x{info['height']}, RADIAL), "
        f"{info['points3D']} points, {info['observations']} observations; reprojection error "
        f"mean {float(err['mean'] if err.get('mean') is not None else 'nan'):.3f} px, "
        f"{err['non_finite']} behind a camera"
    )


if __name__ == "__main__":
    sys.exit(main())
