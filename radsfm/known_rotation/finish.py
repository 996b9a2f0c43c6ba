"""The last steps of ``known_rotation_sfm`` after the bundle adjustments: the filter of the
observations the adjusted model does not fit, the readmission of those it fits, and the written
points' arrays for the PLY.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pycolmap

from radsfm.config import KnownRotationConfig
from radsfm.io.colmap import detach_observations
from radsfm.known_rotation.problem import KnownRotationProblem
from radsfm.known_rotation.writing import complete_model, observation_errors, point_xyz


def filter_and_readmit(
    rec: pycolmap.Reconstruction,
    tracks,
    image_ids: np.ndarray,
    problem: KnownRotationProblem,
    keep_point: np.ndarray,
    keep_obs: np.ndarray,
    keep_obs_up: np.ndarray,
    config: KnownRotationConfig,
    stats: dict[str, Any],
    warnings: list[str],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """After the last bundle adjustment: as COLMAP's mapper, the attached observations whose
    reprojection error exceeds max_error are detached (points left with < 2 deleted); then every
    detached observation of the registered images that the final model reprojects within
    max_error is attached back, and the missing points with >= 2 such observations triangulated
    (``writing.complete_model``: radial outliers, observations the LP dropped with their points,
    observations of images resected after the first adjustment). No adjustment follows, so every
    observation written reprojects within max_error of the model written.

    Returns (keep_point, keep_obs, keep_obs_up, errors (M,): pixel error of every kept
    observation, NaN elsewhere); ``stats`` gets the counts."""
    obs_cam, obs_point, xy = problem.obs_cam, problem.obs_point, problem.obs_xy

    def errors(use: np.ndarray) -> np.ndarray:
        X = np.nan_to_num(point_xyz(rec, tracks.point3D_ids)[0])
        return observation_errors(rec, image_ids, obs_cam, obs_point, xy, X, use)

    err = errors(keep_obs_up)
    big = keep_obs_up & ~(err <= config.max_error)
    stats["observations_filtered_after_ba"] = int(big.sum())
    if big.sum() > 0.5 * max(int(keep_obs_up.sum()), 1):
        warnings.append(
            f"the bundle adjustment left {int(big.sum())} of {int(keep_obs_up.sum())} "
            f"observations above {config.max_error:g} px (detached): the distortion "
            "model cannot fit these cameras; "
            + (
                "try another --camera-model or a richer --distortion"
                if config.distortion == "auto" or config.camera_model
                else "try --distortion auto or another model"
            )
        )
    if big.any():
        keep_point = detach_observations(rec, tracks, keep_point, keep_obs, big)
        keep_obs = keep_obs & ~big & keep_point[obs_point]
        keep_obs_up = keep_obs_up & keep_obs
    added, new_obs, stats["points"]["final_readmission"] = complete_model(
        rec, tracks, image_ids, obs_cam, obs_point, xy, keep_obs, config.max_error
    )
    keep_point = keep_point | added
    keep_obs = keep_obs | new_obs
    keep_obs_up = keep_obs_up | new_obs
    return keep_point, keep_obs, keep_obs_up, errors(keep_obs_up)


def written_points(
    rec: pycolmap.Reconstruction,
    tracks,
    obs_point: np.ndarray,
    per_obs: np.ndarray,
    keep_obs: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) positions of the points of ``rec`` (point3D id order) and (K,) the mean of
    ``per_obs`` (an error per observation) over each one's kept observations: the PLY."""
    ids_w = np.array(sorted(rec.points3D.keys()), dtype=np.int64)
    xyz = point_xyz(rec, ids_w)[0].reshape(-1, 3)
    n_pts = len(tracks.point3D_ids)
    fin = np.isfinite(per_obs) & keep_obs
    s = np.bincount(obs_point[fin], per_obs[fin], minlength=n_pts)
    n = np.bincount(obs_point[fin], minlength=n_pts)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s / n
    index = {int(p): k for k, p in enumerate(tracks.point3D_ids)}
    return xyz, np.array([mean[index[int(p)]] for p in ids_w])
