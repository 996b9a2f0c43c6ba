"""
radsfm test- and benchmark-only bindings (not part of the runtime API): bench_radial_solver and bench_two_view (timing loops of `radsfm bench`), ransac_line_fit (LO-RANSAC on a 2D line estimator, for the tests of robust/lo_ransac.h)
"""

from typing import Annotated

import numpy
from numpy.typing import NDArray

import radsfm._core


def bench_radial_solver(solver: str, x: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], X: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], iterations: int = 10000) -> tuple:
    """
    Seconds per call of a solver ('p5p' or a solver name of _core.radial_upgrade) in a C++ loop, and the total number of solutions returned.
    """

def bench_two_view(method: str, model: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], E12: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], px1: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], px2: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], options: radsfm._core.ITDOptions, repeats: int = 3, with_point: bool = False) -> float:
    """
    Single-thread ns per point of a two-view method (itd_newton, itd_halley, itd_newton_batch, itd_halley_batch, itd_quartic, itd_generic, lindstrom, dlt), timed in C++ (best of `repeats`).
    """

def ransac_line_fit(points: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], threshold: float, seed: int = 0, min_iterations: int = 0, max_iterations: int = 10000, confidence: float = 0.99, lo: bool = True, final_refinement: bool = True) -> dict:
    """
    Test-only: LO-RANSAC 2D line fit (a x + b y + c = 0, a^2 + b^2 = 1; MSAC on the point-line
    distance; LO = total least squares on the inliers). Returns a dict with line, inliers,
    num_inliers, inlier_ratio, iterations, lo_runs, refinements, models_evaluated, best_score.
    """
