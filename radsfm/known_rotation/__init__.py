"""``radsfm known-rotation``: camera positions and points from known rotations for 1D radial
cameras, globally optimal in L-infinity (paper 002), then full cameras.

* ``problem``: the problem as flat arrays and its residuals;
* ``lp``: the feasibility LP at one eps (assembly, HiGHS, the C++ structured interior point);
* ``bisection``: ``solve_known_rotation``, the bisection per component with outlier rounds;
* ``radial_ba``: the L2 radial bundle adjustment of the LP solution;
* ``upgrade``: radial cameras -> full cameras (paper 001's solvers with R, t1, t2 known);
* ``bundle_adjust``: the final Ceres bundle adjustment with the rotations held;
* ``resect``: images the upgrade left out, resected on the adjusted points;
* ``finish``: the filter and readmission of observations after the last adjustment;
* ``pipeline``: ``known_rotation_sfm(model, config)``, the library entry point;
* ``outputs``: folder in, folder out (``main``).
"""

from radsfm.errors import KnownRotationError
from radsfm.known_rotation.bisection import (
    ComponentReport,
    KnownRotationResult,
    solve_known_rotation,
)
from radsfm.known_rotation.lp import LPStep, feasibility_lp
from radsfm.known_rotation.outputs import main, write_outputs
from radsfm.known_rotation.pipeline import KnownRotationSfMResult, known_rotation_sfm
from radsfm.known_rotation.problem import (
    KnownRotationProblem,
    pinhole_residuals,
    problem_from_model,
    radial_residuals,
)

__all__ = [
    "ComponentReport",
    "KnownRotationError",
    "KnownRotationProblem",
    "KnownRotationResult",
    "KnownRotationSfMResult",
    "LPStep",
    "feasibility_lp",
    "known_rotation_sfm",
    "main",
    "pinhole_residuals",
    "problem_from_model",
    "radial_residuals",
    "solve_known_rotation",
    "write_outputs",
]
