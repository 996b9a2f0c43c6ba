#!/usr/bin/env python3
"""OpenSfM reconstruction.json -> COLMAP model (thin shell over radsfm.datasets.opensfm_model).

    python data-scripts/opensfm_to_colmap.py RECONSTRUCTION_JSON OUTPUT_MODEL [--tracks FILE |
        --no-tracks] [--index N] [--format bin|txt] [--info FILE.json]

reconstruction.json has no 2D observations: they come from the tracks file (default:
tracks<suffix>.csv beside reconstruction<suffix>.json, else tracks.csv). Without one (or with
--no-tracks) the model has cameras, posed images and 3D points with empty tracks, and a warning is
printed. Camera projection types map to the COLMAP model with the same function (perspective ->
RADIAL, brown -> OPENCV / FULL_OPENCV, fisheye -> RADIAL_FISHEYE, fisheye_opencv ->
OPENCV_FISHEYE, ...). OUTPUT_MODEL (a folder) must not exist; it is written atomically.
"""

from __future__ import annotations

import argparse
import sys

try:  # if radsfm is not importable, main() says so in one line
    from radsfm.datasets.common import run_converter
    from radsfm.datasets.opensfm import opensfm_model, tracks_path_for
except ImportError as e:
    NO_RADSFM, run_converter = str(e), None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reconstruction", metavar="RECONSTRUCTION_JSON")
    ap.add_argument("output", metavar="OUTPUT_MODEL")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--tracks", default=None, help="OpenSfM tracks file (default: found beside)")
    g.add_argument("--no-tracks", action="store_true", help="convert without 2D observations")
    ap.add_argument("--index", type=int, default=0, help="reconstruction in the list (default 0)")
    ap.add_argument("--format", choices=("bin", "txt"), default="bin", help="model files (bin)")
    ap.add_argument("--info", default=None, metavar="FILE", help="write the summary as JSON here")
    args = ap.parse_args(argv)

    if run_converter is None:
        print(
            f"error: cannot import radsfm ({NO_RADSFM}); install it with pip install -e .",
            file=sys.stderr,
        )
        return 1
    tracks = None if args.no_tracks else (args.tracks or tracks_path_for(args.reconstruction))
    return run_converter(
        args.output,
        lambda: opensfm_model(args.reconstruction, tracks, args.index),
        summary,
        fmt=args.format,
        info_path=args.info,
    )


def summary(rec, info) -> str:
    for w in info["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    err = info["reprojection_error"]
    return (
        f"{info['images']} images, cameras {', '.join(info['camera_models'])}, "
        f"{info['points3D']} points, {info['observations']} observations "
        f"({info['track_rows_without_3D_point']} 2D-only track rows); reprojection error mean "
        f"{float(err['mean'] if err.get('mean') is not None else 'nan'):.3f} px"
    )


if __name__ == "__main__":
    sys.exit(main())
