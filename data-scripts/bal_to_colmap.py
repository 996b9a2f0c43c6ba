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
import json
import re
import sys
from pathlib import Path


def parse_size(s: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", s)
    if not m or int(m.group(1)) <= 0 or int(m.group(2)) <= 0:
        raise argparse.ArgumentTypeError(f"image size must look like 1920x1080, got {s!r}")
    return int(m.group(1)), int(m.group(2))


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

    out = Path(args.output)
    if out.exists() or out.is_symlink():
        print(f"error: OUTPUT_MODEL {out} exists; not overwriting it", file=sys.stderr)
        return 1
    try:
        from radsfm.datasets.bal import bal_model
        from radsfm.datasets.common import write_verified
        from radsfm.io.colmap import atomic_output_dir
    except ImportError as e:
        print(
            f"error: cannot import radsfm ({e}); install it with pip install -e .", file=sys.stderr
        )
        return 1
    try:
        rec, info = bal_model(args.problem, args.image_size, args.principal_point)
        with atomic_output_dir(out) as tmp:
            write_verified(rec, tmp, args.format)
        if args.info:
            Path(args.info).write_text(json.dumps(info, indent=2) + "\n")
    except (ValueError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"error: {msg}", file=sys.stderr)
        return 1
    err = info["reprojection_error"]
    print(
        f"wrote {out}: {info['images']} images ({info['width']}x{info['height']}, RADIAL), "
        f"{info['points3D']} points, {info['observations']} observations; reprojection error "
        f"mean {err.get('mean_px', float('nan')):.3f} px, {err['behind_camera']} behind a camera"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
