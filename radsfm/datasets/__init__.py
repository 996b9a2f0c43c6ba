"""Converters of real datasets into COLMAP models (test, benchmark and data-script inputs).

Each converter is a library function returning ``(pycolmap.Reconstruction, info dict)``; the
scripts in ``data-scripts/`` are thin shells over them. Bad input raises a ``DatasetError``
subclass (a ValueError) naming the file and the line or byte offset:

* ``bal_model`` (``radsfm.datasets.bal``): BAL text problems -> one RADIAL camera per image;
* ``bundler_model`` (``radsfm.datasets.bundler``): Bundler v0.3 ``.out`` files -> RADIAL cameras;
* ``libmv_model`` (``radsfm.datasets.libmv``): libmv / Blender binary problems -> one shared camera;
* ``opensfm_model`` (``radsfm.datasets.opensfm``): OpenSfM ``reconstruction.json`` + tracks;
* ``chessboard_model`` (``radsfm.datasets.chessboard``): chessboard photo sets (OpenCV);
* ``fetch`` (``radsfm.datasets.fetch``): downloads of the public originals, SHA-256 verified.

Optional dependencies (OpenCV for the chessboard sets: ``pip install radsfm[data]``) are imported
lazily, inside the functions that need them.
"""

from radsfm.datasets.bal import BALError, bal_model, read_bal
from radsfm.datasets.bundler import BundlerError, bundler_model, read_bundler
from radsfm.datasets.chessboard import (
    OPENCV_MISSING,
    ChessboardError,
    board_points,
    chessboard_model,
    detect_chessboard,
    list_images,
    write_and_verify,
)
from radsfm.datasets.common import DatasetError, reprojection_errors, write_verified
from radsfm.datasets.fetch import DATASETS, FetchError, fetch
from radsfm.datasets.libmv import LibmvError, libmv_model, read_libmv
from radsfm.datasets.opensfm import OpenSfMError, opensfm_model, tracks_path_for

__all__ = [
    "DATASETS",
    "OPENCV_MISSING",
    "BALError",
    "BundlerError",
    "ChessboardError",
    "DatasetError",
    "FetchError",
    "LibmvError",
    "OpenSfMError",
    "bal_model",
    "board_points",
    "bundler_model",
    "chessboard_model",
    "detect_chessboard",
    "fetch",
    "libmv_model",
    "list_images",
    "opensfm_model",
    "read_bal",
    "read_bundler",
    "read_libmv",
    "reprojection_errors",
    "tracks_path_for",
    "write_and_verify",
    "write_verified",
]
