"""Writing the known-rotation solution into the COLMAP model, and the points the radial views do
not determine.

``triangulate_with_cameras``: a 1D radial view constrains a point to one plane (through the
optical axis and its image line, paper 002 Sec. 3); where the planes of a point's views nearly
share a line (``degeneracy.point_uncertainty``: e.g. cameras moving forward along their own
optical axes, whose radial lines of a point are its epipolar lines) the LP position of the point
is arbitrary along its plane. A full camera also observes the distance from the principal point
(through f and the distortion), which is what determines depth under forward motion: such
points are triangulated from the rays of the upgraded cameras instead (midpoint least squares).

``observation_errors``, ``set_poses``, ``unregister``: model edits of ``pipeline``.
"""

from __future__ import annotations

import math

import numpy as np
import pycolmap

from radsfm.cameras import colmap_project
from radsfm.io.model_edits import apply_localizations

# Rays of a triangulated point must span at least this angle (deg) between two of them.
MIN_TRIANGULATION_ANGLE_DEG = 1.0


def triangulate_with_cameras(
    cameras: dict[int, tuple[pycolmap.Camera, pycolmap.Rigid3d]],
    image_ids: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    xy: np.ndarray,
    use: np.ndarray,
    points: np.ndarray,
    num_points: int,
    max_error: float,
    min_angle_deg: float = MIN_TRIANGULATION_ANGLE_DEG,
) -> tuple[np.ndarray, np.ndarray]:
    """Points (indices ``points``) from the used observations of the images in ``cameras``
    (image id -> (camera, cam_from_world)): X minimising sum_i |(I - d_i d_i^T)(X - C_i)|^2 over
    the unit rays d_i (``cam_from_img``, undistorted) from the centres C_i. Returns (X (J, 3),
    ok (J,)): ok where the point has >= 2 rays, its normal matrix sum_i (I - d_i d_i^T) has
    smallest eigenvalue >= 1 - cos(min_angle) (two rays at angle a give exactly 1 - cos a), it is
    in front of every one of its cameras (whose ray it kept) and its median reprojection error
    over all of its rays is <= max_error."""
    want = np.zeros(num_points, bool)
    want[points] = True
    index = {int(i): k for k, i in enumerate(image_ids)}
    sel = use & want[obs_point] & np.isin(obs_cam, [index[i] for i in cameras])
    obs = np.flatnonzero(sel)
    d = np.full((len(obs), 3), np.nan)
    C = np.zeros((len(obs), 3))
    for iid, (cam, pose) in cameras.items():
        m = obs_cam[obs] == index[iid]
        if not m.any():
            continue
        uv = np.asarray(cam.cam_from_img(np.ascontiguousarray(xy[obs[m]], np.float64)), float)
        R = pose.rotation.matrix()
        ray = np.concatenate([uv.reshape(-1, 2), np.ones((int(m.sum()), 1))], axis=1) @ R
        d[m] = ray / np.linalg.norm(ray, axis=1, keepdims=True)
        C[m] = -R.T @ np.asarray(pose.translation, float)
    fin = np.all(np.isfinite(d), axis=1)
    obs, d, C = obs[fin], d[fin], C[fin]
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    pt = obs_point[obs]
    min_lam = 1.0 - math.cos(math.radians(min_angle_deg))

    def solve(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        A = np.zeros((num_points, 3, 3))
        b = np.zeros((num_points, 3))
        np.add.at(A, pt[w], P[w])
        np.add.at(b, pt[w], np.einsum("mab,mb->ma", P[w], C[w]))
        Xs = np.full((num_points, 3), np.nan)
        good = want & (np.bincount(pt[w], minlength=num_points) >= 2)
        lam = np.zeros(num_points)
        lam[good] = np.linalg.eigvalsh(A[good])[:, 0]
        good &= lam >= min_lam
        Xs[good] = np.linalg.solve(A[good], b[good][:, :, None])[:, :, 0]
        return Xs, good

    # Two rounds: a ray far off the others (e.g. a distortion model extrapolated past its data
    # at the image border) is left out of the second, by its angle to the first solution:
    # sin = |(I - d d^T)(X - C)| / |X - C| above 3 x the point's median (and 1e-3 rad).
    X, ok = solve(np.ones(len(obs), bool))
    diff = X[pt] - C
    with np.errstate(invalid="ignore", divide="ignore"):
        ang = np.linalg.norm(np.einsum("mab,mb->ma", P, diff), axis=1) / np.linalg.norm(
            diff, axis=1
        )
    n = np.bincount(pt, minlength=num_points)
    med_ang = np.full(num_points, np.nan)
    order = np.argsort(pt, kind="stable")
    starts = np.searchsorted(pt[order], np.arange(num_points))
    for j in np.flatnonzero(ok):  # one step per triangulated point
        med_ang[j] = float(np.median(ang[order[starts[j] : starts[j] + n[j]]]))
    keep = ~(ang > np.maximum(3.0 * med_ang[pt], 1e-3))
    X, ok = solve(keep)
    # In front of every camera, and reprojecting within max_error (median over its views).
    behind = np.zeros(num_points, bool)
    err = np.full(len(obs), np.inf)
    for iid, (cam, pose) in cameras.items():
        m = (obs_cam[obs] == index[iid]) & ok[pt]
        if not m.any():
            continue
        Xc = X[pt[m]] @ pose.rotation.matrix().T + np.asarray(pose.translation, float)
        behind[pt[m][(Xc[:, 2] <= 0) & keep[m]]] = True
        front = Xc[:, 2] > 0
        e = np.full(int(m.sum()), np.inf)
        e[front] = np.linalg.norm(colmap_project(cam, Xc[front]) - xy[obs[m]][front], axis=1)
        err[np.flatnonzero(m)] = e
    ok &= ~behind
    med = np.full(num_points, np.inf)
    for j in np.flatnonzero(ok):  # one step per triangulated point
        k0 = starts[j]
        med[j] = float(np.median(err[order[k0 : k0 + n[j]]]))
    ok &= med <= max_error
    X[~ok] = np.nan
    return X, ok


def observation_errors(
    rec: pycolmap.Reconstruction,
    image_ids: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    xy: np.ndarray,
    X: np.ndarray,
    use: np.ndarray,
) -> np.ndarray:
    """Pixel reprojection error per observation through the model's cameras (NaN where unused)."""
    err = np.full(len(xy), np.nan)
    for k, iid in enumerate(image_ids):
        m = use & (obs_cam == k)
        if not m.any():
            continue
        im = rec.images[int(iid)]
        P = im.cam_from_world().matrix()
        Xc = X[obs_point[m]] @ P[:, :3].T + P[:, 3]
        err[m] = np.linalg.norm(colmap_project(im.camera, Xc) - xy[m], axis=1)
    return err


def point_xyz(rec: pycolmap.Reconstruction, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3) positions of the points ``ids`` in ``rec`` (NaN for absent ones) and the (J,)
    mask of those present: one step per point, so that the per-observation work that follows is
    a numpy gather."""
    X = np.full((len(ids), 3), np.nan)
    present = np.zeros(len(ids), bool)
    for j, pid in enumerate(ids):
        if rec.exists_point3D(int(pid)):
            X[j] = rec.points3D[int(pid)].xyz
            present[j] = True
    return X, present


def set_poses(rec: pycolmap.Reconstruction, poses: dict[int, pycolmap.Rigid3d]) -> None:
    """Poses of images alone in their frame with a trivial rig (the input cameras kept)."""
    direct, moved = {}, {}
    for iid, pose in poses.items():
        im = rec.images[iid]
        frame = rec.frames[im.frame_id]
        rig = rec.rigs[frame.rig_id]
        if len(list(frame.data_ids)) == 1 and rig.num_sensors() == 1:
            direct[iid] = pose
        else:  # a multi-sensor frame: the image gets its own frame (and a copy of its camera)
            moved[iid] = (pycolmap.Camera(im.camera), pose)
    for iid, pose in direct.items():
        rec.frames[rec.images[iid].frame_id].rig_from_world = pose
    if moved:
        apply_localizations(rec, moved)


def unregister(rec: pycolmap.Reconstruction, image_ids: set[int]) -> None:
    """Deregisters the frames holding only ``image_ids`` (their observations must be detached
    already; COLMAP then writes none of these images). Solved images never share a frame with
    them: ``set_poses`` / ``apply_localizations`` gave those frames of their own."""
    for fid in sorted({rec.images[i].frame_id for i in image_ids}):
        frame = rec.frames[fid]
        if not frame.has_pose:
            continue
        ids = {d.id for d in frame.data_ids if d.sensor_id.type == pycolmap.SensorType.CAMERA}
        if ids <= image_ids:
            rec.deregister_frame(fid)


def complete_points(
    rec: pycolmap.Reconstruction,
    tracks,
    image_ids: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    xy: np.ndarray,
    avail: np.ndarray,
    max_error: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The points not in ``rec`` (indices of ``tracks``) triangulated from their observations
    ``avail`` in the registered images of ``rec`` (``triangulate_with_cameras``, same checks)
    and added under their own point3D ids with those of its observations that reproject within
    max_error. Returns (added (J,), their attached observations (M,))."""
    index = {int(i): k for k, i in enumerate(image_ids)}
    regs = [int(i) for i in rec.reg_image_ids() if int(i) in index]
    cams = {i: (rec.images[i].camera, rec.images[i].cam_from_world()) for i in regs}
    ids = tracks.point3D_ids
    n = len(ids)
    missing = np.array([not rec.exists_point3D(int(p)) for p in ids])
    avail = avail & missing[obs_point] & np.isin(obs_cam, [index[i] for i in regs])
    cand = np.flatnonzero(np.bincount(obs_point[avail], minlength=n) >= 2)
    X, ok = triangulate_with_cameras(cams, image_ids, obs_cam, obs_point, xy, avail, cand, n,
                                     max_error)  # fmt: skip
    # Each observation attached only if it reprojects within max_error (the median test of
    # the triangulation lets a minority of outliers through).
    fit = avail & ok[obs_point]
    for iid, (cam, pose) in cams.items():
        m = np.flatnonzero(fit & (obs_cam == index[iid]))
        Xc = X[obs_point[m]] @ pose.rotation.matrix().T + np.asarray(pose.translation, float)
        fit[m] = np.linalg.norm(colmap_project(cam, Xc) - xy[m], axis=1) <= max_error
    ok &= np.bincount(obs_point[fit], minlength=n) >= 2
    order = np.argsort(obs_point, kind="stable")
    starts = np.searchsorted(obs_point[order], np.arange(n + 1))
    for j in np.flatnonzero(ok):  # one step per added point
        track = pycolmap.Track()
        for o in order[starts[j] : starts[j + 1]]:
            if fit[o]:
                track.add_element(int(tracks.obs_image_ids[o]), int(tracks.obs_point2D_idxs[o]))
        p = pycolmap.Point3D()
        p.xyz = X[j]
        p.track = track
        rec.add_point3D_with_id(int(ids[j]), p)
    return ok, fit & ok[obs_point]


def readmit_observations(
    rec: pycolmap.Reconstruction,
    tracks,
    image_ids: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    xy: np.ndarray,
    attached: np.ndarray,
    max_error: float,
) -> np.ndarray:
    """Observations of the points in ``rec`` not ``attached`` (radial outliers, detached
    before the adjustment) in its registered images that the full camera reprojects within
    ``max_error`` px: attached back. A radial observation near the principal point (forward
    motion: the focus of expansion) has an unstable line direction and can be a radial outlier
    while its pixel is exact. Returns the readmitted (M,)."""
    ids = tracks.point3D_ids
    X, present = point_xyz(rec, ids)
    registered = np.array([rec.images[int(i)].has_pose for i in image_ids], bool)
    candidates = ~attached & present[obs_point] & registered[obs_cam]
    err = observation_errors(rec, image_ids, obs_cam, obs_point, xy, X, candidates)
    back = candidates & (err <= max_error)
    for o in np.flatnonzero(back):  # one step per readmitted observation
        rec.add_observation(
            int(ids[obs_point[o]]),
            pycolmap.TrackElement(int(tracks.obs_image_ids[o]), int(tracks.obs_point2D_idxs[o])),
        )
    return back


def complete_model(
    rec: pycolmap.Reconstruction,
    tracks,
    image_ids: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    xy: np.ndarray,
    attached: np.ndarray,
    max_error: float,
) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """After the bundle adjustment: the missing points triangulated with the adjusted cameras
    (``complete_points``), then the detached observations of every
    written point that reproject within max_error readmitted (``readmit_observations``).
    Returns (added points (J,), attached observations (M,), counts)."""
    # Radial outliers included: an observation near the principal point (forward motion: the
    # focus of expansion) has an unstable radial line and can be a radial outlier while its
    # pixel is exact; every attached observation reprojects within max_error.
    avail = np.ones(len(obs_cam), bool)
    added, new_obs = complete_points(rec, tracks, image_ids, obs_cam, obs_point, xy, avail,
                                     max_error)  # fmt: skip
    back = readmit_observations(rec, tracks, image_ids, obs_cam, obs_point, xy,
                                attached | new_obs, max_error)  # fmt: skip
    counts = {"points_added": int(added.sum()), "observations_readmitted": int(back.sum())}
    return added, new_obs | back, counts


def behind_cameras(
    rec: pycolmap.Reconstruction,
    tracks,
    image_ids: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    attached: np.ndarray,
) -> np.ndarray:
    """The ``attached`` observations whose point lies behind (or in the plane of) its registered
    camera: Ceres cannot evaluate them (a re-solved pose keeps >= 90% of its points in front,
    not all). (M,) bool."""
    X, _ = point_xyz(rec, tracks.point3D_ids)
    out = np.zeros(len(obs_cam), bool)
    for k, iid in enumerate(image_ids):  # one step per image
        m = np.flatnonzero(attached & (obs_cam == k))
        if not len(m) or not rec.images[int(iid)].has_pose:
            continue
        pose = rec.images[int(iid)].cam_from_world()
        Xm = X[obs_point[m]]
        z = Xm @ pose.rotation.matrix()[2] + pose.translation[2]
        out[m[~(z > 1e-9 * max(float(np.nanmax(np.abs(Xm), initial=0.0)), 1.0))]] = True
    return out
