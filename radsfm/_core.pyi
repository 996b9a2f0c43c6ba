"""
radsfm C++ core. COLMAP camera models (projection, unprojection, Jacobians); two-view triangulation (ITD for division and generic models, Lindstrom's niter2, DLT/midpoint) and the multi-view track triangulator; COLMAP binary model I/O; the radial-distortion absolute pose solvers (1D radial P5P, the D/U rational-model upgrade solvers, Sturm and polynomial eigenvalue root finders); per-image localisation with unknown focal length and rational distortion (LO-RANSAC, localize_radial) and the rational-model projection; the structured interior point solver of the known-rotation L-infinity SfM feasibility LP; the reports' error statistics.
"""

from collections.abc import Sequence
from typing import Annotated

import numpy
from numpy.typing import NDArray


def camera_model_supported(model_id: int) -> bool:
    """True if the COLMAP camera model id is implemented."""

def camera_num_params(model_id: int) -> int:
    """Number of parameters of a COLMAP camera model (-1 if unsupported)."""

def camera_model_name(model_id: int) -> str:
    """COLMAP name of a camera model id ('UNKNOWN' if unsupported)."""

def camera_img_from_cam(model_id: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], points: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple[NDArray[numpy.float64], NDArray[numpy.bool_]]:
    """
    Camera-frame points (N,3) -> (pixels (N,2), valid (N,)); z <= 1e-12 is invalid.
    """

def camera_img_from_cam_uv(model_id: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], uv: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple[NDArray[numpy.float64], NDArray[numpy.bool_]]:
    """Normalised coordinates (N,2) -> (pixels (N,2), valid (N,))."""

def camera_cam_from_img(model_id: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], pixels: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple[NDArray[numpy.float64], NDArray[numpy.bool_]]:
    """Pixels (N,2) -> (normalised uv (N,2), valid (N,))."""

def camera_img_from_cam_jacobian(model_id: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], points: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple[NDArray[numpy.float64], NDArray[numpy.float64], NDArray[numpy.bool_]]:
    """Points (N,3) -> (pixels (N,2), d pixel / d point (N,2,3), valid (N,))."""

def camera_img_from_cam_uv_jacobian(model_id: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], uv: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple[NDArray[numpy.float64], NDArray[numpy.float64], NDArray[numpy.bool_]]:
    """uv (N,2) -> (pixels (N,2), d pixel / d uv (N,2,2), valid (N,))."""

def camera_cam_from_img_jacobian(model_id: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], pixels: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple[NDArray[numpy.float64], NDArray[numpy.float64], NDArray[numpy.bool_]]:
    """Pixels (N,2) -> (uv (N,2), d uv / d pixel (N,2,2), valid (N,))."""

def camera_params_jacobian(model_id: int, width: int, height: int, params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], uv: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple[NDArray[numpy.float64], NDArray[numpy.float64], NDArray[numpy.bool_]]:
    """uv (N,2) -> (pixels (N,2), d pixel / d params (N,2,P), valid (N,))."""

class ITDOptions:
    def __init__(self) -> None: ...

    @property
    def eps1(self) -> float: ...

    @eps1.setter
    def eps1(self, arg: float, /) -> None: ...

    @property
    def eps2(self) -> float: ...

    @eps2.setter
    def eps2(self, arg: float, /) -> None: ...

    @property
    def max_iterations(self) -> int: ...

    @max_iterations.setter
    def max_iterations(self, arg: int, /) -> None: ...

    @property
    def lambda_solver(self) -> str: ...

    @lambda_solver.setter
    def lambda_solver(self, arg: str, /) -> None: ...

    @property
    def max_newton_iterations(self) -> int: ...

    @max_newton_iterations.setter
    def max_newton_iterations(self, arg: int, /) -> None: ...

    def check(self) -> None: ...

class TrackTriangulationOptions:
    def __init__(self) -> None: ...

    @property
    def method(self) -> str: ...

    @method.setter
    def method(self, arg: str, /) -> None: ...

    @property
    def itd(self) -> ITDOptions: ...

    @itd.setter
    def itd(self, arg: ITDOptions, /) -> None: ...

    @property
    def max_error_px(self) -> float: ...

    @max_error_px.setter
    def max_error_px(self, arg: float, /) -> None: ...

    @property
    def min_tri_angle_deg(self) -> float: ...

    @min_tri_angle_deg.setter
    def min_tri_angle_deg(self, arg: float, /) -> None: ...

    @property
    def refine(self) -> bool: ...

    @refine.setter
    def refine(self, arg: bool, /) -> None: ...

    @property
    def max_pairs(self) -> int: ...

    @max_pairs.setter
    def max_pairs(self, arg: int, /) -> None: ...

    @property
    def lo_candidates(self) -> int: ...

    @lo_candidates.setter
    def lo_candidates(self, arg: int, /) -> None: ...

    @property
    def lo_iterations(self) -> int: ...

    @lo_iterations.setter
    def lo_iterations(self, arg: int, /) -> None: ...

    @property
    def min_pairs(self) -> int: ...

    @min_pairs.setter
    def min_pairs(self, arg: int, /) -> None: ...

    @property
    def confidence(self) -> float: ...

    @confidence.setter
    def confidence(self, arg: float, /) -> None: ...

    @property
    def prefer_inliers(self) -> bool: ...

    @prefer_inliers.setter
    def prefer_inliers(self, arg: bool, /) -> None: ...

    @property
    def force_generic_itd(self) -> bool: ...

    @force_generic_itd.setter
    def force_generic_itd(self, arg: bool, /) -> None: ...

    @property
    def seed(self) -> int: ...

    @seed.setter
    def seed(self, arg: int, /) -> None: ...

    @property
    def num_threads(self) -> int: ...

    @num_threads.setter
    def num_threads(self, arg: int, /) -> None: ...

    @property
    def refine_max_iterations(self) -> int: ...

    @refine_max_iterations.setter
    def refine_max_iterations(self, arg: int, /) -> None: ...

    @property
    def refine_step_tolerance(self) -> float: ...

    @refine_step_tolerance.setter
    def refine_step_tolerance(self, arg: float, /) -> None: ...

    @property
    def refine_cost_tolerance(self) -> float: ...

    @refine_cost_tolerance.setter
    def refine_cost_tolerance(self, arg: float, /) -> None: ...

    def check(self) -> None: ...

def track_status_names() -> list[str]:
    """
    Names of the track triangulator's status codes (the status array of triangulate_tracks), indexed by the code: 0 'ok', 1 'too_short', ...
    """

def solve_quartic_real(a: float, b: float, c: float, d: float, e: float) -> list[float]:
    """
    Real roots of a x^4 + b x^3 + c x^2 + d x + e (closed form, Newton-polished).
    """

def itd_division(F: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], x1: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], x2: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], coeffs: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], options: ITDOptions) -> dict:
    """
    ITD for the division model u(x) = [x, y, 1 + a x^2 + b y^2] on N instances; coeffs rows are (a1, b1, a2, b2). status: 0 converged, 1 max iterations, 2 failed.
    """

def itd_cameras(model1: int, width1: int, height1: int, params1: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], model2: int, width2: int, height2: int, params2: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], E12: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], px1: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], px2: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], options: ITDOptions, force_generic: bool = False, method: str = 'itd', batch: bool = True) -> dict:
    """
    Two-view correction of N pixel pairs between two COLMAP cameras with uvh1^T E12 uvh2 = 0: ITD (distorted-image optimum) or Lindstrom's niter2 on undistorted points. batch=True runs ITD in lock-step lanes (same results to round-off, faster).
    """

def lindstrom_niter2(F: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], x1: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], x2: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple:
    """Lindstrom's niter2 for pinhole points with [x1;1]^T F [x2;1] = 0."""

def triangulate_dlt(R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], rays: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> object:
    """
    Linear (DLT) triangulation from cam_from_world poses and camera-frame rays; None if degenerate.
    """

def triangulate_midpoint(R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], rays: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> object:
    """Midpoint triangulation; None if degenerate."""

class ViewSet:
    def __init__(self, model_ids: Annotated[NDArray[numpy.int32], dict(order='C', device='cpu', writable=False)], widths: Annotated[NDArray[numpy.int32], dict(order='C', device='cpu', writable=False)], heights: Annotated[NDArray[numpy.int32], dict(order='C', device='cpu', writable=False)], params: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], image_camera: Annotated[NDArray[numpy.int32], dict(order='C', device='cpu', writable=False)], R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> None:
        """
        Cameras (C,) with params (C, 16) padded, and per image its camera index and cam_from_world R (I,3,3), t (I,3).
        """

    @property
    def num_images(self) -> int: ...

    def project(self, image: int, X: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple:
        """
        The inner loops' projection (ViewKernel: the camera model resolved once) of world points X (N,3) into an image: pixels (N,2), d pixel / d X (N,2,3) and valid (N,) (NaN where invalid).
        """

    def triangulate_tracks(self, offsets: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], obs_image: Annotated[NDArray[numpy.int32], dict(order='C', device='cpu', writable=False)], obs_xy: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], begin: int, end: int, options: TrackTriangulationOptions) -> dict:
        """
        Robust re-triangulation of tracks [begin, end). Returns per-track xyz and status (0 ok, 1 too short, 2 no valid pair, 3 too few inliers, 4 small angle, 5 refine failed) and per-observation inlier flags and reprojection errors for that range, and counters: itd_calls, hypotheses, scored, lo_runs, final_refinements, lm_runs, lm_evaluations, ...
        """

    def reprojection_errors(self, offsets: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], obs_image: Annotated[NDArray[numpy.int32], dict(order='C', device='cpu', writable=False)], obs_xy: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], xyz: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], threads: int = 0) -> NDArray[numpy.float64]:
        """
        Distorted reprojection error (px) per observation; inf if behind the camera.
        """

def read_images_bin(path: str) -> dict:
    """Read COLMAP images.bin into flat arrays (points2D in CSR form)."""

def gather_observations(file_image_ids: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], points2D_offsets: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], xy: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], registered_ids: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], track_image_ids: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], track_point2D_idxs: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)]) -> tuple:
    """
    Dense image index and pixel of every track element; returns (code, first_bad, obs_image_index, obs_xy) with code 0 ok, 1 unknown image, 2 point2D_idx out of range, 3 image without pose, 4 non-finite xy.
    """

def read_points3D_bin(path: str) -> dict:
    """Read COLMAP points3D.bin into flat arrays (tracks in CSR form)."""

def write_images_bin(path: str, image_ids: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], qvec: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], tvec: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], camera_ids: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], names: Sequence[str], points2D_offsets: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)] | None, xy: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], point3D_ids: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)]) -> int:
    """
    Write COLMAP images.bin from flat arrays (read_images_bin's; point3D_ids -1: none). points2D_offsets None: every image without points2D (xy, point3D_ids ignored). Returns the number of images.
    """

def write_points3D_bin(path: str, point3D_ids: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], xyz: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], rgb: Annotated[NDArray[numpy.uint8], dict(order='C', device='cpu', writable=False)], error: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], track_offsets: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], track_image_ids: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], track_point2D_idxs: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], keep_point: Annotated[NDArray[numpy.bool_], dict(order='C', device='cpu', writable=False)] | None = None, keep_obs: Annotated[NDArray[numpy.bool_], dict(order='C', device='cpu', writable=False)] | None = None) -> int:
    """
    Write COLMAP points3D.bin from flat arrays (read_points3D_bin's, tracks in CSR form): only the points with keep_point and, of their tracks, the elements with keep_obs (None: all). Returns the number of points written.
    """

def check_tracks(image_ids: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], points2D_offsets: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], links: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], point3D_ids: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], xyz: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], track_offsets: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], track_image_ids: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)], track_point2D_idxs: Annotated[NDArray[numpy.uint32], dict(order='C', device='cpu', writable=False)]) -> tuple:
    """
    Consistency of the tracks (points3D.bin's arrays) with images.bin's (links: each point2D's point3D id, -1 none), kind by kind; returns (code, index, other): 0 consistent, 1 non-finite point (index: the point, other: how many), 2 track element in an unknown image, 3 point2D index out of range, 4 observation listed twice (index, other: the two track elements), 5 point2D linking another point3D (index: the track element).
    """

def sturm_real_roots(coeffs: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], lo: float = float('-inf'), hi: float = float('inf')) -> NDArray[numpy.float64]:
    """
    Distinct real roots in (lo, hi] of the polynomial c[0] x^n + ... + c[n] (Sturm bisection + Newton), sorted.
    """

def p5p_radial_1d(x: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], X: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> list:
    """
    Minimal 1D radial camera from 5 correspondences (x centred/scaled, X world): list of {R, t (t1, t2)}; handles planar scenes.
    """

def p5p_radial_1d_nonminimal(x: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], X: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], refine_iterations: int = 10) -> list:
    """
    Least-squares 1D radial camera from N >= 5 correspondences, sorted by angular cost.
    """

def radial_upgrade(solver: str, x: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], X: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], damping: float = 0.0, polish_iterations: int = 5) -> list:
    """
    Upgrade a 1D radial pose (R, t1, t2) to a full camera: solver = a code of rational_models() (case-insensitive, e.g. 'd20'), optionally with the suffix '_pep' (solved as the polynomial eigenvalue problem (14), e.g. 'd30_pep'; 'd33' always is). Returns a list of {R, t (3,), f, model, mu, lambda}.
    """

def radial_upgrade_generic(model: str, np: int, nd: int, x: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], X: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], damping: float = 0.0, polish_iterations: int = 5) -> list:
    """
    Generic univariate hidden-variable upgrade for U(np, nd) / D(np, nd) (eliminated matrix at most 4x4).
    """

def solve_pep_real(coeffs: Sequence[Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]], imag_tol: float = 1e-08, balance: bool = True) -> tuple:
    """
    Real solutions of sum_k t^k A_k v = 0 (coeffs = [A_0, A_1, ...], square; balance: of the companion matrix): returns (t sorted, list of unit v, size of the linearisation, path: 0 eig, 1 reversed eig, 2 QZ).
    """

class RationalModelInfo:
    """
    A named rational radial model with a minimal upgrade solver (rational_models()).
    """

    @property
    def code(self) -> str:
        """Model code, e.g. 'D20' (the model argument of localize_radial)."""

    @property
    def name(self) -> str:
        """The paper's notation, e.g. 'D(2,0)'."""

    @property
    def kind(self) -> str:
        """'D' (distortion model) or 'U' (undistortion model)."""

    @property
    def num_mu(self) -> int:
        """Numerator coefficients mu (np)."""

    @property
    def num_lambda(self) -> int:
        """Denominator coefficients lambda (nd)."""

    @property
    def minimal_sample(self) -> int:
        """Minimal sample of the upgrade solver, 2 + num_mu + num_lambda."""

    def __repr__(self) -> str: ...

def rational_models() -> list[RationalModelInfo]:
    """
    The catalogue of named rational radial models (D10, D20, ...), in its order.
    """

class RansacOptions:
    """
    LO-RANSAC settings (robust/lo_ransac.h); the defaults of localize_radial.
    """

    def __init__(self) -> None: ...

    @property
    def max_error(self) -> float:
        """
        Inlier threshold in the estimator's error units (localize_radial: pixels).
        """

    @max_error.setter
    def max_error(self, arg: float, /) -> None: ...

    @property
    def min_iterations(self) -> int: ...

    @min_iterations.setter
    def min_iterations(self, arg: int, /) -> None: ...

    @property
    def max_iterations(self) -> int: ...

    @max_iterations.setter
    def max_iterations(self, arg: int, /) -> None: ...

    @property
    def confidence(self) -> float:
        """Confidence of the adaptive stopping rule."""

    @confidence.setter
    def confidence(self, arg: float, /) -> None: ...

    @property
    def seed(self) -> int: ...

    @seed.setter
    def seed(self, arg: int, /) -> None: ...

    @property
    def lo(self) -> bool:
        """Local optimisation on every new best model."""

    @lo.setter
    def lo(self, arg: bool, /) -> None: ...

    @property
    def lo_max_rounds(self) -> int:
        """Inliers -> refine -> rescore rounds per LO run (while improving)."""

    @lo_max_rounds.setter
    def lo_max_rounds(self, arg: int, /) -> None: ...

    @property
    def lo_max_points(self) -> int:
        """
        LO in the loop refines on at most this many inliers, evenly strided (0: all).
        """

    @lo_max_points.setter
    def lo_max_points(self, arg: int, /) -> None: ...

    @property
    def lo_max_runs(self) -> int:
        """
        LO runs in the loop (only on a new best model, never twice from one inlier set).
        """

    @lo_max_runs.setter
    def lo_max_runs(self, arg: int, /) -> None: ...

    @property
    def final_refinement(self) -> bool:
        """
        One more local optimisation of the best model after the loop, on all its inliers.
        """

    @final_refinement.setter
    def final_refinement(self, arg: bool, /) -> None: ...

    @property
    def preemptive_points(self) -> int:
        """
        Subset size of the preemptive test (models that cannot match the best model's
        inlier ratio on it are not scored on all the data; 0: off, off if N <= 2 m).
        """

    @preemptive_points.setter
    def preemptive_points(self, arg: int, /) -> None: ...

    def check(self) -> None:
        """Raises ValueError naming the first invalid setting."""

def localize_radial(points2D: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], points3D: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], principal_point: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], scale: float, model: str, max_error: float | None = None, min_iterations: int | None = None, max_iterations: int | None = None, confidence: float | None = None, seed: int | None = None, lo: bool | None = None, refine: bool | None = None, *, options: RansacOptions | None = None) -> dict:
    """
    Localise one image from 2D-3D matches with unknown focal length and rational radial
    distortion (Larsson et al. ICCV 2019): LO-RANSAC over 1D radial P5P + upgrade solver,
    MSAC on the distorted pixel reprojection error, LO = non-minimal P5P + damped upgrade +
    Levenberg-Marquardt on (R, t, f, mu, lambda).

    points2D (N,2) pixels, points3D (N,3) world, principal_point (2,) pixels (= distortion
    centre), scale: normalisation in pixels (e.g. image half-diagonal), model: a code of
    rational_models() (D33: sample of 8). RANSAC settings: options (a RansacOptions; default
    RansacOptions()), overridden by the keywords that are given: max_error (inlier threshold
    in pixels), min_iterations, max_iterations, confidence, seed, lo (local optimisation on
    each new best model), refine (final refinement of the best model,
    RansacOptions.final_refinement).

    Returns a dict: success, R (3,3), t (3,) (cam_from_world, world units), f (PIXELS), mu,
    lambda (lists), model, inliers (N,) bool, num_inliers, iterations, lo_runs, lo_skipped
    (new best models without LO: same inlier set as an earlier LO, or lo_max_runs reached),
    models_evaluated (camera hypotheses generated) = hypotheses_preempted (rejected by the
    preemptive test on a subset) + hypotheses_scored_full, poses (1D radial P5P poses),
    poses_rejected (by the radial checks before the upgrade), solutions_rejected (upgrade
    solutions with f <= 0 or a non-monotone distortion over the sample), best_score (MSAC,
    px^2), mean_error_px (over inliers), message (why it failed). Pixel convention of the distortion: h(r) = (1 + sum mu_k r^2k) / (1 + sum
    lambda_k r^2k) takes r = |p| (D: x - pp = f h(|p|) p, p pinhole projection) or
    r = |x - pp| / f (U: p = h(r) (x - pp) / f), i.e. radii in units of f pixels; these are
    scale-free, so mu and lambda are the same in normalised and pixel units and only f
    carries the scale.
    """

def project_radial(points3D: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], f: float, mu: Sequence[float], lambda_: Sequence[float], model: str, principal_point: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> tuple:
    """
    Project world points (N,3) with a rational radial camera (cam_from_world R, t; f in
    pixels; model 'D'/'U' or e.g. 'D20'; mu, lambda in the scale-free convention of
    localize_radial).
    Returns (pixels (N,2), valid (N,) bool); invalid (behind the camera or outside the
    invertible region of the model) points get NaN.
    """

def radial_normal_equations(points2D: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], points3D: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], R: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], t: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], f: float, mu: Sequence[float], lambda_: Sequence[float], model: str) -> tuple:
    """
    Gauss-Newton normal equations of the localisation's refinement at a camera: (H = J^T J
    (P,P), g = J^T r (P,), cost = |r|^2, ok) over parameters (rotation-vector update dw with R <- exp(dw) R,
    t, f, mu, lambda), residuals r_i = f h p_i - x_i with x (N,2) centred on the principal
    point (pixels), analytic J. ok is False (H, g, cost NaN) if a point is not projectable.
    """

def distort_radius(r: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], mu: Sequence[float], lambda_: Sequence[float], model: str) -> tuple:
    """
    Pinhole radius |p| -> distorted radius |x| / f (D: r h(r); U: 1D Newton inverse of
    r h(r)). Returns (radii, valid).
    """

def undistort_radius(r: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], mu: Sequence[float], lambda_: Sequence[float], model: str) -> tuple:
    """
    Distorted radius |x| / f -> pinhole radius |p| (U: r h(r); D: 1D Newton inverse).
    Returns (radii, valid).
    """

def ransac_required_iterations(inlier_ratio: float, sample_size: int, confidence: float, min_iterations: int = 0, max_iterations: int = 1000000) -> int:
    """
    Adaptive RANSAC iteration count ceil(log(1 - confidence) / log(1 - w^s)), clamped.
    """

class ReducedCameraSystem:
    """
    Sparse reduced camera system of a bundle adjustment with the points eliminated (optim/reduced_camera_system.h): S = blockdiag(U) - sum over the pairs of observations (m, n) of each point of Y_m W_n^T, factorised by a sparse Cholesky on the pattern of cameras that share points, analysed once.
    """

    def __init__(self, dc: int, dp: int, num_cameras: int, num_points: int, obs_cam: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], obs_point: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)]) -> None:
        """
        dc unknowns per camera, dp per point; obs_cam / obs_point (M,) per observation.
        """

    @property
    def num_blocks(self) -> int: ...

    @property
    def num_pairs(self) -> int: ...

    def solve(self, U: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], Y: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], W: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], rhs: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> NDArray[numpy.float64] | None:
        """
        x = S^-1 rhs for U (num_cameras, dc, dc), Y = W V^-1 and W (M, dc, dp) per observation; None if S is not positive definite.
        """

class IpmOptions:
    """Settings of known_rotation_lp_ipm (lp/known_rotation_ipm.h)."""

    def __init__(self) -> None: ...

    @property
    def max_iterations(self) -> int: ...

    @max_iterations.setter
    def max_iterations(self, arg: int, /) -> None: ...

    @property
    def tolerance(self) -> float:
        """Primal / dual residuals and relative gap."""

    @tolerance.setter
    def tolerance(self, arg: float, /) -> None: ...

    @property
    def verbose(self) -> bool:
        """One line per iteration on stderr."""

    @verbose.setter
    def verbose(self, arg: bool, /) -> None: ...

    @property
    def early_stop(self) -> bool:
        """Stop as soon as the multipliers certify s* > 0 (stop_reason 2)."""

    @early_stop.setter
    def early_stop(self, arg: bool, /) -> None: ...

    @property
    def mehrotra_start(self) -> bool:
        """Mehrotra's starting point (else: rows 1 inside, uniform multipliers)."""

    @mehrotra_start.setter
    def mehrotra_start(self, arg: bool, /) -> None: ...

    @property
    def refinement_steps(self) -> int:
        """Iterative refinement steps of each normal-equations solve (at most)."""

    @refinement_steps.setter
    def refinement_steps(self, arg: int, /) -> None: ...

    @property
    def schur(self) -> int:
        """
        Schur complement: 0 auto (cheapest flop estimate), 1 dense on the cameras, 2 sparse on the cameras, 3 dense on the points (cameras eliminated first).
        """

    @schur.setter
    def schur(self, arg: int, /) -> None: ...

def known_rotation_lp_ipm(Rd: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], cam: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], pt: Annotated[NDArray[numpy.int64], dict(order='C', device='cpu', writable=False)], A: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], B: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], H: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], c: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], void_obs: Annotated[NDArray[numpy.bool_], dict(order='C', device='cpu', writable=False)], num_cameras: int, num_points: int, gauge: int, box: float, max_iterations: int | None = None, tolerance: float | None = None, verbose: bool | None = None, early_stop: bool | None = None, refinement_steps: int | None = None, *, options: IpmOptions | None = None, l1: bool = False, cheir_rhs: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)] | None = None) -> dict:
    """
    Solve the known-rotation feasibility LP at one eps by the structured interior point method (Schur complement on the points); returns t, X, s, per-observation multipliers, convergence flag, iterations and final residuals. Settings: options (an IpmOptions, default IpmOptions()), overridden by the keywords that are given. cheir_rhs: the right-hand sides b_o > 0 of the cheirality rows h^T v >= b_o (None: 1). l1: the L1 LP of outlier removal by duality instead (one slack s_o >= 0 per observation in all its rows, cheirality rows -h^T v - s_o <= -cheir_rhs_o, minimise sum s_o; s is that sum and slack_obs the s_o).
    """

def summarize_errors(x: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], mask: Annotated[NDArray[numpy.bool_], dict(order='C', device='cpu', writable=False)] | None, percents: Sequence[float], hist_max: float = 0.0, hist_bins: int = 0) -> dict:
    """
    Of the finite x[mask]: count, non_finite (selected but not finite), mean, max, rms, percentiles (numpy.percentile's linear method, the same floats) and, with hist_max > 0, histogram: hist_bins counts of bin floor(x hist_bins / hist_max) clamped to the range, and over: how many exceed hist_max.
    """

def errors_by_radius(radius: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], before: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], after: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], keep: Annotated[NDArray[numpy.bool_], dict(order='C', device='cpu', writable=False)], bins: int = 10) -> tuple:
    """
    (edges, rows): per bin of the radius over [0, max(1, max finite radius)] (numpy.linspace edges; [lo, hi), the last [lo, hi]) the observations, those kept, and of the kept finite errors before / after their count, median and mean (0 where the count is 0).
    """

def radius_from_principal_point(obs_image: Annotated[NDArray[numpy.int32], dict(order='C', device='cpu', writable=False)], obs_xy: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], cx: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], cy: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)], inv_half_diag: Annotated[NDArray[numpy.float64], dict(order='C', device='cpu', writable=False)]) -> NDArray[numpy.float64]:
    """
    |xy - (cx, cy)| * inv_half_diag of each observation, per its image row obs_image.
    """
