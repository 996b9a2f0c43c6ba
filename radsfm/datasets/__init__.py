"""Converters of real datasets into COLMAP models (test, benchmark and data-script inputs).

Each converter is a library function; the scripts in ``data-scripts/`` are thin shells over them.
Optional dependencies (OpenCV for the chessboard sets: ``pip install radsfm[data]``) are imported
lazily, inside the functions that need them.
"""

from radsfm.datasets.chessboard import (
    OPENCV_MISSING,
    ChessboardError,
    board_points,
    chessboard_model,
    detect_chessboard,
    list_images,
    write_and_verify,
)

__all__ = [
    "OPENCV_MISSING",
    "ChessboardError",
    "board_points",
    "chessboard_model",
    "detect_chessboard",
    "list_images",
    "write_and_verify",
]
