"""Seeded synthetic data with ground truth, shared by the tests, the demo and the benchmarks.

* ``scenes``: COLMAP models of a synthetic scene (``make_synthetic_model``), every camera model;
* ``two_view``: two-view instances for the triangulation methods (paper 000);
* ``radial``: instances for the radial pose solvers (paper 001);
* ``known_rotation``: known-rotation scenes with polynomial distortion (paper 002);
* ``reference``: an independent reference optimum of the two-view distorted error.
"""

from radsfm.synthetic.scenes import (
    DEFAULT_DISTORTION,
    SyntheticModel,
    SyntheticOptions,
    default_distortion,
    make_synthetic_model,
)

__all__ = [
    "DEFAULT_DISTORTION",
    "SyntheticModel",
    "SyntheticOptions",
    "default_distortion",
    "make_synthetic_model",
]
