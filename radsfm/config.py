"""Typed configuration of every command: frozen dataclasses with documented defaults.

Resolution order (later wins): the defaults below < ``--config FILE`` (YAML, ``yaml.safe_load``) <
``--set key=value`` (repeatable; ``key`` is ``section.option`` or, inside a command, just ``option``
of that command's section; values are parsed as YAML scalars). ``configs/default.yaml`` is generated
from these dataclasses (``python -m radsfm.config``) and a test keeps the two equal.

Long module: one frozen dataclass per command section with a documented default per option; the
generated ``configs/default.yaml`` is their one listing, and a file per section would scatter the
shared validation helpers.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from radsfm import _core
from radsfm.cameras import SUPPORTED_MODELS, check_camera_model
from radsfm.engine import check_engine
from radsfm.errors import ConfigError
from radsfm.rational import (
    AUTO_CANDIDATES,
    AUTO_PENALTY,
    IMPLEMENTED,
    paper_name,
    parse_distortion,
)

__all__ = [
    "BATCH_COMMANDS",
    "BatchConfig",
    "Config",
    "ConfigError",
    "DemoConfig",
    "ITDConfig",
    "KnownRotationConfig",
    "LocalizeConfig",
    "RetriangulateConfig",
    "default_yaml",
    "load_config",
    "to_dict",
]

# The defaults that the C++ core's options structs hold, written once there (the sections below
# quote them): track triangulation, ITD, and the LO-RANSAC of localize.
_TRACK = _core.TrackTriangulationOptions()
_ITD = _core.ITDOptions()
_RANSAC = _core.RansacOptions()
# retriangulate.method: the two-view hypotheses of a track.
TRIANGULATION_METHODS = ("itd", "lindstrom", "dlt")
# itd.lambda_solver: the root of (15) per ITD iteration.
LAMBDA_SOLVERS = ("halley", "newton", "quartic")
# known_rotation.lp_method: 'structured' is the interior point method of the C++ core on the LP's
# bundle-adjustment structure (HiGHS when it does not fit or is undecided); 'ipm' / 'simplex':
# HiGHS only; 'auto': structured where it fits, else HiGHS.
LP_METHODS = ("auto", "structured", "ipm", "simplex")
# known_rotation.scheme, the next level of the bisection: "bisection" (midpoint / geometric) or
# "dinkelbach". Regula falsi (Illinois) on the LP's optimal slack s*(eps) was measured worse than
# both (15 LPs against 11 on hloc-sacre-coeur): s* is far steeper above eps* than below it.
SCHEMES = ("bisection", "dinkelbach")
# known_rotation.outliers: outlier removal at max_error (known_rotation.bisection).
OUTLIER_METHODS = ("duality", "witness")
_MODEL_NAMES = " ".join(paper_name(c) for c in IMPLEMENTED)


def _opt(default: Any, help: str, **kw: Any) -> Any:
    if isinstance(default, (list, dict)) or dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata={"help": help}, **kw)
    return field(default=default, metadata={"help": help}, **kw)


@dataclass(frozen=True)
class ITDConfig:
    lambda_solver: str = _opt(
        _ITD.lambda_solver,
        "root of (15) per iteration: 'halley' (cubic-convergent refinement, default), 'newton' "
        "(Sec. 2.3), both from lambda = 0 then warm-started, or 'quartic' (closed form, "
        "smallest |lambda|, eq. 18)",
    )
    eps1: float = _opt(
        _ITD.eps1, "stop when the relative change of the cost is below this (Alg. 1)"
    )
    eps2: float = _opt(_ITD.eps2, "stop when the cost (squared px) is below this (Alg. 1)")
    max_iterations: int = _opt(_ITD.max_iterations, "Alg. 1 maxiter")

    def check(self) -> None:
        _check_common(self, "itd")
        if self.lambda_solver not in LAMBDA_SOLVERS:
            raise ConfigError("itd.lambda_solver must be 'halley', 'newton' or 'quartic'")
        if not self.eps1 > 0 or not self.eps2 >= 0:
            raise ConfigError("itd.eps1 must be > 0 and itd.eps2 >= 0")
        if self.max_iterations < 1:
            raise ConfigError("itd.max_iterations must be >= 1")


# Limits every option of that name has, in every section (the core's types and the machine's):
# integers go to C++ ints (int32) except the seeds (uint64; below 2^63 for Python's seed mixing);
# every float option is finite; and these upper bounds, past which a value only exhausts memory
# or time (a grid of fit_grid^2 rays, one thread per core, a pixel threshold beyond any image).
INT32_MAX = 2**31 - 1
SEED_MAX = 2**63 - 1
UPPER_LIMITS: dict[str, float] = {
    "threads": 1024,
    "workers": 1024,
    "chunks": 1_000_000,
    "fit_grid": 1000,
    "max_error": 1e6,
    "max_pairs": 1_000_000,
    "lo_candidates": 10_000,
    "max_lps": 100_000,
}


def _check_common(obj: Any, where: str) -> None:
    """The limits above for every field of a section (nested sections have their own check)."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        name = f"{where}.{f.name}"
        if isinstance(v, bool) or dataclasses.is_dataclass(v):
            continue
        if isinstance(v, int):
            hi = SEED_MAX if f.name == "seed" else INT32_MAX
            hi = int(min(hi, UPPER_LIMITS.get(f.name, hi)))
            if v > hi:
                raise ConfigError(f"{name} must be at most {hi}, got {v}")
            if v < -INT32_MAX:
                raise ConfigError(f"{name} must be at least -{INT32_MAX}, got {v}")
        elif isinstance(v, float):
            if not math.isfinite(v):
                raise ConfigError(f"{name} must be a finite number, got {v}")
            hi_f = UPPER_LIMITS.get(f.name)
            if hi_f is not None and v > hi_f:
                raise ConfigError(f"{name} must be at most {hi_f:g}, got {v:g}")


def _check_candidates(candidates: Any, penalty: float, where: str) -> None:
    """``candidates`` and ``auto_penalty`` of distortion: auto (localize, known_rotation)."""
    if not isinstance(candidates, list) or not candidates:
        raise ConfigError(f"{where}.candidates must be a non-empty list of models")
    for c in candidates:
        if str(c).strip().lower() == "auto":
            raise ConfigError(f"{where}.candidates cannot contain 'auto'")
        parse_distortion(c, f"{where}.candidates")
    if not 0 <= penalty < float("inf"):
        raise ConfigError(f"{where}.auto_penalty must be a finite number >= 0")


def _check_focal_range(fr: Any, where: str) -> None:
    if (
        not isinstance(fr, list)
        or len(fr) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in fr)
        or not 0 < fr[0] < fr[1] < float("inf")
    ):
        raise ConfigError(
            f"{where}.focal_range must be [min, max] with 0 < min < max (x image diagonal)"
        )


@dataclass(frozen=True)
class EngineOptions:
    """Where a command's independent tasks run (``radsfm.engine``); the first fields of the
    sections of the commands that distribute (retriangulate: chunks of tracks, localize: images)."""

    engine: str = _opt(
        "local",
        "where the tasks run: local (this process, or local worker processes when workers > 1) "
        "or dask (the workers of a Dask scheduler at address, or of a LocalCluster started for "
        "the run); results are identical",
    )
    address: str = _opt("", "engine dask: scheduler address tcp://host:port; empty: LocalCluster")
    workers: int = _opt(
        0,
        "worker processes: engine local, 0 or 1 = this process (its threads), N > 1 = N local "
        "processes; engine dask without address, LocalCluster workers (0 = one per core)",
    )

    def check_engine(self, where: str) -> None:
        check_engine(self.engine, self.address, self.workers, where)


@dataclass(frozen=True)
class RetriangulateConfig(EngineOptions):
    method: str = _opt(
        _TRACK.method,
        "two-view hypotheses: itd (optimal in the distorted image), "
        "lindstrom (optimal in the undistorted image), dlt (linear)",
    )
    max_error: float = _opt(
        _TRACK.max_error_px, "MSAC threshold and inlier test, distorted reprojection error (px)"
    )
    min_tri_angle: float = _opt(_TRACK.min_tri_angle_deg, "minimum triangulation angle (degrees)")
    refine: bool = _opt(
        _TRACK.refine, "multi-view Levenberg-Marquardt on the inliers' distorted error"
    )
    max_pairs: int = _opt(_TRACK.max_pairs, "two-view hypotheses per track (all pairs when fewer)")
    min_pairs: int = _opt(
        _TRACK.min_pairs, "long (sampled) tracks: minimum pair hypotheses before adaptive stop"
    )
    confidence: float = _opt(
        _TRACK.confidence,
        "long tracks: stop once RANSAC's bound log(1-c)/log(1-w^2) "
        "is met for the best inlier ratio w",
    )
    lo_iterations: int = _opt(
        _TRACK.lo_iterations,
        "Levenberg-Marquardt iterations per local optimisation (of a new best hypothesis; the "
        "winner is then refined to convergence)",
    )
    lo_candidates: int = _opt(
        _TRACK.lo_candidates,
        "local optimisations per track at most: each new best hypothesis (more inliers, then "
        "lower MSAC) is refined on its inliers and re-scored, once per inlier set (LO-RANSAC)",
    )
    select: str = _opt(
        "inliers" if _TRACK.prefer_inliers else "msac",
        "pick among refined candidates by 'inliers' (count, then MSAC; "
        "COLMAP's support measure) or by 'msac' score alone",
    )
    refine_max_iterations: int = _opt(
        _TRACK.refine_max_iterations, "Levenberg-Marquardt iterations per point"
    )
    drop_short_tracks: bool = _opt(
        False, "delete points with fewer than 2 observations instead of refusing the model"
    )
    threads: int = _opt(_TRACK.num_threads, "worker threads (0 = all cores)")
    chunks: int = _opt(
        0, "tracks are split into this many tasks (balanced by observations; 0 = 2 per worker)"
    )
    seed: int = _opt(
        _TRACK.seed, "seed of the pair sampling of long tracks (per track, thread-independent)"
    )
    plots: bool = _opt(True, "write plots/*.png")
    ply: bool = _opt(True, "write points.ply coloured by reprojection error")
    itd: ITDConfig = _opt(ITDConfig(), "ITD solver (paper 000, Algorithm 1)")

    def check(self) -> None:
        _check_common(self, "retriangulate")
        if self.method not in TRIANGULATION_METHODS:
            raise ConfigError("retriangulate.method must be one of itd, lindstrom, dlt")
        if not self.max_error > 0:
            raise ConfigError("retriangulate.max_error must be > 0 px")
        if not 0 <= self.min_tri_angle < 90:
            raise ConfigError("retriangulate.min_tri_angle must be in [0, 90) degrees")
        if self.max_pairs < 1:
            raise ConfigError("retriangulate.max_pairs must be >= 1")
        if self.min_pairs < 1 or self.lo_iterations < 1:
            raise ConfigError("retriangulate.min_pairs and lo_iterations must be >= 1")
        if not 0.0 < self.confidence < 1.0:
            raise ConfigError("retriangulate.confidence must be in (0, 1)")
        if self.select not in ("inliers", "msac"):
            raise ConfigError("retriangulate.select must be 'inliers' or 'msac'")
        if self.lo_candidates < 1:
            raise ConfigError("retriangulate.lo_candidates must be >= 1")
        if self.refine_max_iterations < 1:
            raise ConfigError("retriangulate.refine_max_iterations must be >= 1")
        if self.threads < 0:
            raise ConfigError("retriangulate.threads must be >= 0")
        self.check_engine("retriangulate")
        if self.chunks < 0:
            raise ConfigError("retriangulate.chunks must be >= 0 (0 = 2 per worker)")
        if self.seed < 0:
            raise ConfigError("retriangulate.seed must be >= 0")
        self.itd.check()


CAMERA_SHARING = ("shared", "per-image")


# localize.camera_model: every camera written in the model of its input camera.
KEEP_INPUT_MODEL = "input"


@dataclass(frozen=True)
class LocalizeConfig(EngineOptions):
    distortion: str = _opt(
        "auto",
        "rational model of paper 001: auto (run the candidates, pick by a BIC-like score), or one "
        f"of {_MODEL_NAMES} (also written D10, U01, ...)",
    )
    candidates: list = _opt(
        [paper_name(c) for c in AUTO_CANDIDATES], "distortion: auto: the models tried per image"
    )
    auto_penalty: float = _opt(
        AUTO_PENALTY,
        "distortion: auto: score = sum of min(e^2, max_error^2) / sigma^2 + auto_penalty * "
        "(distortion params) * ln(matches), sigma from the best candidate's median inlier error; "
        "the lowest score wins (1 = BIC; 2 prefers the simpler model a bit more)",
    )
    cameras: str = _opt(
        "shared",
        "shared: the images of one input camera keep ONE camera (per-image estimates, their "
        "consensus, then a joint refinement of all their poses and the shared focal length and "
        "distortion); per-image: every localised image gets its own camera (paper 001)",
    )
    shared_rounds: int = _opt(
        5, "cameras: shared: joint refinements with re-selected inliers, at most this many"
    )
    refine_principal_point: bool = _opt(
        False,
        "cameras: shared: refine the principal point too in the joint refinement (many views "
        "determine it; each joint round keeps a move only if its Wald statistic exceeds 2 ln N, "
        "and the input's is kept if the refined one leaves the image)",
    )
    drop_short_tracks: bool = _opt(
        False,
        "delete the input's points with fewer than 2 observations from the output (they are "
        "used as matches either way; kept unchanged, with a warning, when false)",
    )
    camera_model: str = _opt(
        "",
        "COLMAP model written per localised image; empty: D(1,0) SIMPLE_RADIAL, D(2,0) RADIAL, "
        "D(3,0) FULL_OPENCV, U(0,1) SIMPLE_DIVISION, other models refitted; any other name is "
        "refitted (least squares on a grid of rays through the inliers); input: each camera's "
        "own input model",
    )
    max_error: float = _opt(
        _RANSAC.max_error, "MSAC threshold and inlier test, distorted reprojection error (px)"
    )
    min_iterations: int = _opt(_RANSAC.min_iterations, "LO-RANSAC minimum iterations")
    max_iterations: int = _opt(_RANSAC.max_iterations, "LO-RANSAC maximum iterations")
    confidence: float = _opt(
        _RANSAC.confidence, "LO-RANSAC confidence of the adaptive stopping rule"
    )
    lo: bool = _opt(_RANSAC.lo, "local optimisation on every new best model (LO-RANSAC)")
    refine: bool = _opt(
        _RANSAC.final_refinement, "final Levenberg-Marquardt on R, t, f and the distortion"
    )
    min_matches: int = _opt(16, "images with fewer 2D-3D matches are not localised")
    min_inliers: int = _opt(12, "a localisation with fewer inliers is rejected (input kept)")
    fit_grid: int = _opt(40, "refit to a COLMAP model: grid of rays per axis")
    planar_ratio: float = _opt(
        1e-3,
        "degeneracy: the inlier points are a planar scene when their smallest / largest principal "
        "extent is below this",
    )
    fronto_parallel_deg: float = _opt(
        15.0,
        "degeneracy: a planar scene whose normal is within this angle (deg) of the optical axis "
        "is flagged (paper 001 Sec. 4.3: f, depth and distortion trade off). The angle is that "
        "of the ESTIMATED pose, which for a face-on view is itself tilted by the ~10 deg "
        "rotation error of the degenerate solution (fisheye chessboard set: left-0000, true "
        "2.6 deg, is estimated at 13 deg), so the threshold must clear ~13 deg; views "
        "estimated at >= 19 deg there have f std <= 3 %, the ones < 15 deg mostly 5-25 %",
    )
    max_focal_rel_std: float = _opt(
        0.05,
        "degeneracy: flag when the relative std of f (Gauss-Newton covariance of pose, f and "
        "distortion at the inliers, sigma = residual RMS) exceeds this (the views of the fisheye "
        "chessboard set with f within 5 % of the reference have <= 3 %)",
    )
    focal_range: list = _opt(
        [0.05, 20.0], "degeneracy: plausible f as a multiple of the image diagonal [min, max]"
    )
    on_degenerate: str = _opt(
        "keep",
        "degenerate images: keep (write the localisation, warn) or reject (keep the input pose "
        "and camera, reason 'degenerate: ...')",
    )
    threads: int = _opt(0, "worker threads over images (0 = all cores)")
    seed: int = _opt(_RANSAC.seed, "RANSAC seed (per image: seed and image id, thread-independent)")
    plots: bool = _opt(True, "write plots/*.png (per image distortion curve and residuals)")
    plots_max_images: int = _opt(
        20,
        "per-image plots for at most this many images (0 = every image): first the images not "
        "localised, then the largest median error after; each takes ~0.25 s, so a large model "
        "would spend most of its run drawing. plots/all_images_residuals.png covers every image",
    )

    def check(self) -> None:
        _check_common(self, "localize")
        parse_distortion(self.distortion, "localize.distortion")
        _check_candidates(self.candidates, self.auto_penalty, "localize")
        if self.camera_model and self.camera_model.lower() != KEEP_INPUT_MODEL:
            check_camera_model(self.camera_model, "localize.camera_model")
        if self.cameras not in CAMERA_SHARING:
            raise ConfigError(
                f"localize.cameras must be one of {', '.join(CAMERA_SHARING)}, got {self.cameras!r}"
            )
        if not 1 <= self.shared_rounds <= 100:
            raise ConfigError("localize.shared_rounds must be in [1, 100]")
        if not 0 < self.max_error < float("inf"):
            raise ConfigError("localize.max_error must be a finite number > 0 px")
        if self.min_iterations < 1 or self.max_iterations < self.min_iterations:
            raise ConfigError(
                "localize.min_iterations must be >= 1 and max_iterations >= min_iterations"
            )
        if not 0.0 < self.confidence < 1.0:
            raise ConfigError("localize.confidence must be in (0, 1)")
        if self.min_matches < 5 or self.min_inliers < 5:
            raise ConfigError("localize.min_matches and min_inliers must be >= 5")
        if self.fit_grid < 4:
            raise ConfigError("localize.fit_grid must be >= 4")
        if self.plots_max_images < 0:
            raise ConfigError("localize.plots_max_images must be >= 0 (0 = every image)")
        if not 0 < self.planar_ratio < 1:
            raise ConfigError("localize.planar_ratio must be in (0, 1)")
        if not 0 <= self.fronto_parallel_deg <= 90:
            raise ConfigError("localize.fronto_parallel_deg must be in [0, 90] deg")
        if not self.max_focal_rel_std > 0:
            raise ConfigError("localize.max_focal_rel_std must be > 0")
        _check_focal_range(self.focal_range, "localize")
        if self.on_degenerate not in ("keep", "reject"):
            raise ConfigError(
                f"localize.on_degenerate must be keep or reject, got {self.on_degenerate!r}"
            )
        if self.threads < 0:
            raise ConfigError("localize.threads must be >= 0")
        self.check_engine("localize")
        if self.seed < 0:
            raise ConfigError("localize.seed must be >= 0")


@dataclass(frozen=True)
class KnownRotationConfig:
    tolerance: float = _opt(1e-3, "bisection stops when eps_upper - eps_lower <= this (px)")
    max_error: float = _opt(4.0, "outlier rounds until the L-infinity radial error is <= this (px)")
    lp_method: str = _opt(
        "auto", "LP method: structured (radsfm's IPM), ipm or simplex (HiGHS), or auto"
    )
    eps_upper: float = _opt(
        200.0, "initial upper bound of the bisection (px); 0: from the data (max |x - pp|)"
    )
    time_limit: float = _opt(300.0, "HiGHS time limit per LP (s)")
    max_outlier_rounds: int = _opt(
        100, "outlier rounds (either rule; detach, re-solve) at most; 0: no outlier removal"
    )
    outliers: str = _opt(
        "duality",
        "outlier removal at max_error: duality (one L1 LP, a slack per observation, removes every "
        "observation with a positive slack per round) or witness (the support of the infeasible "
        "LP's multipliers per round)",
    )
    duality_rounds: int = _opt(
        5, "outliers: duality: L1 rounds at most (then witness rounds if still infeasible)"
    )
    duality_tol: float = _opt(
        1e-3, "outliers: duality: a slack counts as positive above this x the median |v| (scale)"
    )
    readmit: bool = _opt(
        True,
        "outliers: duality: observations removed by a round that the first max_error-feasible "
        "solution fits within max_error are put back (points left with no LP observation "
        "triangulated against its cameras), then those the optimum fits (bisection resumed)",
    )
    scheme: str = _opt("bisection", "bisection or dinkelbach (upper bound updates)")
    box: float = _opt(1e3, "LP box |t|, |X| <= box (the cheirality bound sets the scale >= 1)")
    min_views: int = _opt(3, "points seen by fewer radial views are not determined (dropped)")
    witness_rel: float = _opt(
        0.5, "outliers: observations whose LP multipliers exceed this fraction of the largest"
    )
    max_lps: int = _opt(200, "LPs per bisection at most (safety)")
    lp_form: str = _opt("dual", "dual (the LP dual passed explicitly) or primal (slack LP)")
    hybrid: bool = _opt(
        True,
        "once the bisection bracket is within 10% of the upper bound, solve the remaining LPs by "
        "dual simplex warm-started from the previous basis (components of <= 8000 observations: "
        "measured 2x faster there, slower on larger ones)",
    )
    distortion: str = _opt(
        "auto",
        "upgrade model of paper 001 per camera (R, t1, t2 known): auto (lowest auto score over "
        f"the candidates, as in localize) or one of {_MODEL_NAMES}",
    )
    candidates: list = _opt(
        [paper_name(c) for c in AUTO_CANDIDATES], "distortion: auto: the models tried per camera"
    )
    auto_penalty: float = _opt(
        AUTO_PENALTY,
        "distortion: auto: penalty per distortion parameter of the auto score (as in localize)",
    )
    camera_model: str = _opt(
        "",
        "COLMAP model written per image; empty: the natural one of the distortion model "
        "(D(2,0) RADIAL, ...), else refitted as in localize",
    )
    no_upgrade: bool = _opt(
        False,
        "stop after the LP: write poses (R, t1, t2, t3 = 0), the input cameras and the LP points",
    )
    min_observations: int = _opt(
        8, "upgrade: cameras with fewer inlier observations keep their input camera (reported)"
    )
    radial_ba: bool = _opt(
        True,
        "L2 radial bundle adjustment of the LP solution (t1, t2, points; rotations fixed) before "
        "the upgrade: the minimax solution is not the maximum-likelihood one",
    )
    radial_ba_max_iterations: int = _opt(50, "radial bundle adjustment: LM iterations at most")
    ba: bool = _opt(True, "full bundle adjustment (pycolmap) after the upgrade, rotations fixed")
    ba_max_iterations: int = _opt(100, "bundle adjustment: Ceres iterations")
    fit_grid: int = _opt(40, "refit to a COLMAP model: grid of rays per axis")
    focal_range: list = _opt(
        [0.05, 20.0],
        "plausible f as a multiple of the image diagonal [min, max]: an upgrade or a bundle "
        "adjustment outside it is not accepted (the camera keeps its input camera; reported)",
    )
    max_focal_rel_std: float = _opt(
        0.1,
        "upgrade: a focal length whose relative std from the normal equations (t3, f, distortion; "
        "R, t1, t2, points held) exceeds this is not accepted: pinhole fallback, with the input "
        "focal when its own fit does not determine f either (reported)",
    )
    seed: int = _opt(0, "HiGHS random seed")
    plots: bool = _opt(True, "write plots/*.png (bisection convergence, residual histograms)")

    @property
    def eps_upper_or_none(self) -> float | None:
        """The bisection's initial upper bound, None: from the data (eps_upper 0)."""
        return self.eps_upper if self.eps_upper > 0 else None

    def check(self) -> None:
        _check_common(self, "known_rotation")
        for name in ("tolerance", "max_error", "time_limit", "box"):
            if not 0 < getattr(self, name) < float("inf"):
                raise ConfigError(f"known_rotation.{name} must be a finite number > 0")
        if not 0 <= self.eps_upper < float("inf"):
            raise ConfigError("known_rotation.eps_upper must be a finite number >= 0")
        if self.lp_method not in LP_METHODS:
            raise ConfigError(f"known_rotation.lp_method must be one of {', '.join(LP_METHODS)}")
        if self.scheme not in SCHEMES:
            raise ConfigError(f"known_rotation.scheme must be one of {', '.join(SCHEMES)}")
        if self.lp_form not in ("dual", "primal"):
            raise ConfigError("known_rotation.lp_form must be dual or primal")
        if self.min_views < 2 or self.max_lps < 1 or self.max_outlier_rounds < 0:
            raise ConfigError(
                "known_rotation.min_views must be >= 2, max_lps >= 1, max_outlier_rounds >= 0"
            )
        if self.outliers not in OUTLIER_METHODS:
            raise ConfigError(
                f"known_rotation.outliers must be one of {', '.join(OUTLIER_METHODS)}"
            )
        if self.duality_rounds < 0 or not 0 < self.duality_tol < 1:
            raise ConfigError(
                "known_rotation.duality_rounds must be >= 0 and duality_tol in (0, 1)"
            )
        if not 0 < self.witness_rel <= 1:
            raise ConfigError("known_rotation.witness_rel must be in (0, 1]")
        parse_distortion(self.distortion, "known_rotation.distortion")
        _check_candidates(self.candidates, self.auto_penalty, "known_rotation")
        if self.camera_model:
            check_camera_model(self.camera_model, "known_rotation.camera_model")
        if self.min_observations < 5 or self.ba_max_iterations < 1 or self.fit_grid < 4:
            raise ConfigError(
                "known_rotation.min_observations must be >= 5, ba_max_iterations >= 1, "
                "fit_grid >= 4"
            )
        if not self.max_focal_rel_std > 0:
            raise ConfigError("known_rotation.max_focal_rel_std must be > 0")
        if self.radial_ba_max_iterations < 1:
            raise ConfigError("known_rotation.radial_ba_max_iterations must be >= 1")
        _check_focal_range(self.focal_range, "known_rotation")
        if self.seed < 0:
            raise ConfigError("known_rotation.seed must be >= 0")


BATCH_COMMANDS = ("retriangulate", "localize", "known-rotation", "refine")


REFINE_STEPS = ("localize", "retriangulate", "ba")


@dataclass(frozen=True)
class RefineConfig:
    camera_model: str = _opt(
        "auto",
        "auto: the camera model is chosen from the data (a short bundle adjustment of each of "
        "the input's model and model_candidates on a subsample, compared by the auto score; then "
        "localize's own choice per camera), or a COLMAP model name used throughout",
    )
    model_candidates: list = _opt(
        ["OPENCV_FISHEYE", "FULL_OPENCV", "RADIAL"],
        "camera_model: auto: the COLMAP models tried beside the input's",
    )
    steps: list = _opt(
        list(REFINE_STEPS),
        "the steps of a round, in order: localize (shared cameras), retriangulate, ba",
    )
    rounds: int = _opt(3, "rounds at most; a round that does not lower the cost ends the run")
    max_error: float = _opt(
        4.0, "bundle adjustment: Cauchy loss scale and COLMAP's filter threshold (px)"
    )
    min_tri_angle: float = _opt(1.5, "COLMAP's filter: points below this angle are removed (deg)")
    ba_max_iterations: int = _opt(100, "bundle adjustment: Ceres iterations")
    first_ba_iterations: int = _opt(
        25,
        "Ceres iterations of the first bundle adjustment (before the rounds, which continue it): "
        "from the model selection's start it crawls (on a 60-image room, 2% of the cost in 100 "
        "iterations of ~1 s) where a round's localisation and re-triangulation move further",
    )
    select_points: int = _opt(
        400, "camera_model: auto: 3D points (evenly subsampled) of the model-selection runs"
    )
    fix_points: bool = _opt(
        False,
        "the 3D points are known (a calibration target): bundle adjustment keeps them, and "
        "retriangulate is skipped",
    )
    refine_principal_point: bool = _opt(
        True,
        "localize's joint refinement of each shared camera refines its principal point; with "
        "fix_points (a calibration target determines it) the bundle adjustments refine it too",
    )
    known_rotation: bool = _opt(
        False,
        "start from radsfm known-rotation (positions and points solved from the input's "
        "rotations; the known_rotation section applies) instead of the input's positions and "
        "points: for rotations you trust (IMU, rotation averaging) and positions you do not",
    )
    min_improvement: float = _opt(
        0.01, "a round must lower the cost (median error) by this fraction to continue"
    )
    ba_cost_tolerance: float = _opt(
        1e-4,
        "a bundle adjustment is kept, and preferred for the output, unless it raises the cost "
        "by more than this fraction: it minimises a Cauchy loss over its own observations, the "
        "cost is truncated squared errors over the input's, and within this the two rank the "
        "same states differently (the adjustment is the joint estimate of everything)",
    )
    min_kept_inliers: float = _opt(
        0.99,
        "a model is written only if it keeps this fraction of the input's observations within "
        "max_error (and its mean and median errors and images registered are no worse)",
    )
    seed: int = _opt(0, "seed of every random choice (localize's and retriangulate's too)")
    threads: int = _opt(0, "worker threads (0 = all cores)")
    plots: bool = _opt(True, "write plots/*.png")

    def check(self) -> None:
        _check_common(self, "refine")
        if self.camera_model != "auto":
            check_camera_model(self.camera_model, "refine.camera_model")
        for m in self.model_candidates:
            check_camera_model(str(m), "refine.model_candidates")
        bad = [s for s in self.steps if s not in REFINE_STEPS]
        if bad or not self.steps:
            raise ConfigError(
                f"refine.steps must be a non-empty list of {', '.join(REFINE_STEPS)}, got "
                f"{list(self.steps)}"
            )
        if not 1 <= self.rounds <= 100:
            raise ConfigError("refine.rounds must be in [1, 100]")
        if not 0 < self.max_error < float("inf"):
            raise ConfigError("refine.max_error must be a finite number > 0 px")
        if not 0 <= self.min_tri_angle < 90:
            raise ConfigError("refine.min_tri_angle must be in [0, 90) deg")
        if self.ba_max_iterations < 1 or self.first_ba_iterations < 1 or self.select_points < 100:
            raise ConfigError(
                "refine.ba_max_iterations and first_ba_iterations must be >= 1, select_points "
                ">= 100"
            )
        if not 0 <= self.min_improvement < 1:
            raise ConfigError("refine.min_improvement must be in [0, 1)")
        if not 0 <= self.ba_cost_tolerance < 1:
            raise ConfigError("refine.ba_cost_tolerance must be in [0, 1)")
        if not 0 <= self.min_kept_inliers <= 1:
            raise ConfigError("refine.min_kept_inliers must be in [0, 1]")
        if self.threads < 0 or self.seed < 0:
            raise ConfigError("refine.threads and refine.seed must be >= 0")


@dataclass(frozen=True)
class BatchConfig:
    commands: list = _opt(
        ["retriangulate", "localize", "known-rotation"],
        "commands run on every model found under ROOT (each with its own section of this file)",
    )
    engine: str = _opt(
        "local",
        "where the runs go: local (worker processes; this process when workers = 1) or dask "
        "(the workers of a Dask scheduler at address, or of a LocalCluster started for the run)",
    )
    address: str = _opt("", "engine dask: scheduler address tcp://host:port; empty: LocalCluster")
    workers: int = _opt(0, "runs at a time: local processes / LocalCluster workers (0 = cores)")
    plots: bool = _opt(True, "write OUT/summary.png")

    def check(self) -> None:
        _check_common(self, "batch")
        if (
            not isinstance(self.commands, list)
            or not self.commands
            or any(c not in BATCH_COMMANDS for c in self.commands)
        ):
            raise ConfigError(
                f"batch.commands must be a non-empty list of {', '.join(BATCH_COMMANDS)}, "
                f"got {self.commands!r}"
            )
        if len(set(self.commands)) != len(self.commands):
            raise ConfigError(f"batch.commands lists a command twice: {self.commands!r}")
        check_engine(self.engine, self.address, self.workers, "batch")


@dataclass(frozen=True)
class DemoConfig:
    camera_model: str = _opt("SIMPLE_DIVISION", "COLMAP model of the synthetic GoPro-like camera")
    num_images: int = _opt(10, "synthetic images")
    num_points: int = _opt(5000, "synthetic 3D points")
    noise_px: float = _opt(1.0, "Gaussian pixel noise (px)")
    distortion_error: float = _opt(0.05, "relative error on the distortion written in the model")
    point_init_noise: float = _opt(0.05, "noise on the input points' positions (scene units)")
    outlier_ratio: float = _opt(0.02, "fraction of observations replaced by random pixels")
    seed: int = _opt(0, "seed of the synthetic scene")
    localize: bool = _opt(True, "also localise every image of the re-triangulated model")
    known_rotation: bool = _opt(
        True, "also run known-rotation on a smaller scene of the same camera (garbage positions)"
    )
    known_rotation_points: int = _opt(300, "points of the known-rotation scene")

    def check(self) -> None:
        _check_common(self, "demo")
        if self.num_images < 2 or self.num_points < 1:
            raise ConfigError("demo needs num_images >= 2 and num_points >= 1")
        if self.known_rotation_points < 20:
            raise ConfigError("demo.known_rotation_points must be >= 20")
        if self.camera_model not in SUPPORTED_MODELS:
            raise ConfigError(
                f"demo.camera_model must be a COLMAP camera model name, got "
                f"{self.camera_model!r} (one of {', '.join(SUPPORTED_MODELS)})"
            )
        for name in ("noise_px", "distortion_error", "point_init_noise"):
            if not 0 <= getattr(self, name) < float("inf"):
                raise ConfigError(f"demo.{name} must be a finite number >= 0")
        if not 0 <= self.outlier_ratio <= 1:
            raise ConfigError("demo.outlier_ratio must be in [0, 1]")


@dataclass(frozen=True)
class Config:
    retriangulate: RetriangulateConfig = _opt(RetriangulateConfig(), "radsfm retriangulate")
    localize: LocalizeConfig = _opt(
        LocalizeConfig(), "radsfm localize (pose, focal length and distortion per image)"
    )
    known_rotation: KnownRotationConfig = _opt(
        KnownRotationConfig(),
        "radsfm known-rotation (L-infinity positions and points of 1D radial cameras, then "
        "full cameras)",
    )
    refine: RefineConfig = _opt(
        RefineConfig(),
        "radsfm refine (localize, retriangulate and bundle adjustment in rounds; the localize "
        "and retriangulate sections above apply to its steps)",
    )
    batch: BatchConfig = _opt(
        BatchConfig(), "radsfm batch (the commands on every model under a folder, one summary)"
    )
    demo: DemoConfig = _opt(DemoConfig(), "radsfm demo (synthetic example)")

    def check(self) -> None:
        self.retriangulate.check()
        self.localize.check()
        self.known_rotation.check()
        self.refine.check()
        self.batch.check()
        self.demo.check()


def to_dict(obj: Any) -> dict[str, Any]:
    return dataclasses.asdict(obj)


@functools.cache
def _unique_key_loader() -> type:
    """yaml.safe_load's loader, refusing a key given twice in one mapping (YAML keeps the last
    one silently, which hides a typo'd override). Built on first use: PyYAML's import is a
    noticeable part of a command's start-up and most runs read no YAML."""
    import yaml

    def construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                raise ConfigError(
                    f"the key {key!r} is given twice (lines {seen[key] + 1} and "
                    f"{key_node.start_mark.line + 1})"
                )
            seen[key] = key_node.start_mark.line
        return loader.construct_mapping(node, deep=deep)

    class UniqueKeyLoader(yaml.SafeLoader):
        pass

    mapping_tag = yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG
    UniqueKeyLoader.add_constructor(mapping_tag, construct_mapping)
    return UniqueKeyLoader


def _split_list(raw: str) -> list[str] | None:
    """'[D(1,0), U(0,1)]' -> ['D(1,0)', 'U(0,1)']: a flow list split at the commas outside
    parentheses (YAML would split 'D(1,0)' itself); None if ``raw`` is not a bracketed list."""
    t = raw.strip()
    if not (t.startswith("[") and t.endswith("]")):
        return None
    items, depth, cur = [], 0, ""
    for ch in t[1:-1]:
        depth += ch == "("
        depth -= ch == ")"
        if ch == "," and depth == 0:
            items.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        items.append(cur.strip())
    return [re.sub(r"^['\"]|['\"]$", "", x) for x in items]


def _merge(obj: Any, updates: dict[str, Any] | None, where: str) -> Any:
    if updates is None and where:  # a section whose options are all commented out
        return obj
    if not isinstance(updates, dict):
        raise ConfigError(f"{where or 'config'} must be a mapping")
    known = {f.name: f for f in fields(obj)}
    changes: dict[str, Any] = {}
    for key, value in updates.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in known:
            raise ConfigError(f"unknown config key '{name}' (known: {', '.join(known)})")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            changes[key] = _merge(current, value, name)
        else:
            changes[key] = _coerce(value, current, name)
    return dataclasses.replace(obj, **changes)


def _coerce(value: Any, current: Any, name: str) -> Any:
    kind = type(current)
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    if kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads 1e-12 (no dot), nan and inf as strings
            try:
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"{name} must be a number, got {value!r}")
    if kind is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{name} must be a string, got {value!r}")
    return value


def load_config(
    config_file: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    section: str | None = None,
) -> Config:
    """Defaults < YAML file < ``key=value`` overrides; ``section`` resolves bare keys."""
    cfg = Config()
    if config_file is not None or overrides:
        import yaml  # only when there is YAML to read (see _unique_key_loader)
    if config_file is not None:
        path = Path(config_file)
        try:
            data = yaml.load(path.read_text(), Loader=_unique_key_loader())  # noqa: S506 (safe)
        except OSError as e:
            raise ConfigError(f"cannot read config file {path}: {e.strerror}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"config file {path} is not a text (UTF-8) YAML file") from None
        except ConfigError as e:
            raise ConfigError(f"config file {path}: {e}") from None
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
            problem = getattr(e, "problem", None) or str(e).splitlines()[0]
            raise ConfigError(f"config file {path} is not valid YAML: {problem}{where}") from None
        cfg = _merge(cfg, data or {}, "")
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got '{item}'")
        key, raw = item.split("=", 1)
        key = key.strip()
        items = _split_list(raw)
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            value = raw
        if items is not None and isinstance(value, list) and any("(" in x for x in items):
            value = items  # model names such as D(1,0) contain commas
        parts = key.split(".")
        if section is not None:
            # a bare key is the section's own option first (retriangulate's `refine` is not the
            # refine section), then a section name, then the section's again (unknown: its error)
            own = {f.name for f in fields(getattr(cfg, section))}
            if (len(parts) == 1 and parts[0] in own) or parts[0] not in {
                f.name for f in fields(Config)
            }:
                parts = [section, *parts]
        nested: Any = value
        for p in reversed(parts):
            nested = {p: nested}
        cfg = _merge(cfg, nested, "")
    cfg.check()
    return cfg


def default_yaml() -> str:
    """configs/default.yaml: every option with its default and a comment."""
    import yaml

    lines = [
        "# radsfm: every option of every command with its default.",
        "# Override with --config FILE (same layout, only what you change) and",
        "# --set section.option=value. Generated by `python -m radsfm.config`.",
        "",
    ]

    def emit(obj: Any, indent: int) -> None:
        for f in fields(obj):
            value = getattr(obj, f.name)
            pad = "  " * indent
            lines.append(f"{pad}# {f.metadata.get('help', '')}")
            if dataclasses.is_dataclass(value):
                lines.append(f"{pad}{f.name}:")
                emit(value, indent + 1)
            else:
                dumped = yaml.safe_dump(value, default_flow_style=True).strip()
                dumped = dumped.removesuffix("\n...").removesuffix("...").strip()
                lines.append(f"{pad}{f.name}: {dumped}")
        if indent == 0:
            return

    cfg = Config()
    for f in fields(cfg):
        lines.append(f"# {f.metadata['help']}")
        lines.append(f"{f.name}:")
        emit(getattr(cfg, f.name), 1)
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.stdout.write(default_yaml())
