"""Known-rotation SfM when the radial views do not determine the points: cameras moving forward
along their own optical axes (BAL Ladybug's geometry), against the ground truth."""

from __future__ import annotations

import math

import numpy as np
import pycolmap
import pytest

from radsfm.config import KnownRotationConfig
from radsfm.datasets.common import CameraSpec, ImageSpec, build_reconstruction
from radsfm.io.colmap import Model
from radsfm.known_rotation import known_rotation_sfm, problem_from_model
from radsfm.known_rotation.bundle_adjust import bundle_adjust
from radsfm.known_rotation.degeneracy import POINT_DETERMINED_RATIO, determined_points
from radsfm.known_rotation.writing import triangulate_with_cameras
from radsfm.pointclouds import similarity_registration

F, W, H = 400.0, 800, 600


def _rot(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    th = math.radians(deg)
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def forward_scene(seed=0, noise=0.5):
    """Cameras on the world z axis: 10 look along it (within 4 deg), 6 look sideways (80 deg
    about y, towards +x). Points ahead in a street (seen by the forward cameras only) and on a
    wall at x = 5 (seen by the sideways ones). RADIAL cameras, k1 = -0.05, 0.5 px noise.
    Returns (rec, R (I,3,3), t (I,3), X (J,3), forward (I,) bool)."""
    rng = np.random.default_rng(seed)
    Rs, ts, fwd = [], [], []
    for k, z in enumerate(np.linspace(0.0, 6.0, 16)):
        side = k % 8 in (1, 4, 6)
        axis = rng.normal(size=3)
        R = (_rot([0, 1, 0], -80) if side else np.eye(3)) @ _rot(axis, rng.uniform(1, 4))
        C = np.array([0.0, 0.0, z]) + rng.normal(size=3) * 0.05
        Rs.append(R)
        ts.append(-R @ C)
        fwd.append(not side)
    R, t = np.array(Rs), np.array(ts)
    street = np.column_stack(
        [rng.uniform(-4, 4, 300), rng.uniform(-2, 2, 300), rng.uniform(8, 25, 300)]
    )
    wall = np.column_stack(
        [rng.uniform(4, 6, 200), rng.uniform(-2, 2, 200), rng.uniform(-3, 9, 200)]
    )
    X = np.concatenate([street, wall])
    k1 = -0.05
    images, obs_pt, obs_img, obs_idx = [], [], [], []
    for i in range(len(R)):
        Y = X @ R[i].T + t[i]
        u = Y[:, :2] / Y[:, 2:3]
        r2 = (u * u).sum(1)
        xy = F * u * (1 + k1 * r2)[:, None] + [W / 2, H / 2]
        xy += rng.normal(size=xy.shape) * noise
        ok = (Y[:, 2] > 0.5) & (xy[:, 0] > 0) & (xy[:, 0] < W) & (xy[:, 1] > 0) & (xy[:, 1] < H)
        js = np.flatnonzero(ok)
        images.append(ImageSpec(i + 1, f"im{i}.png", i + 1, R[i], t[i], xy[js]))
        obs_pt += list(js)
        obs_img += [i + 1] * len(js)
        obs_idx += list(range(len(js)))
    cams = [CameraSpec(i + 1, "RADIAL", W, H, np.array([F, W / 2, H / 2, k1, 0.0]))
            for i in range(len(R))]  # fmt: skip
    obs_pt_a = np.array(obs_pt)
    seen = np.bincount(obs_pt_a, minlength=len(X)) >= 2
    keep = seen[obs_pt_a]
    new_id = np.cumsum(seen) - 1
    rec = build_reconstruction(
        cams, images, np.arange(int(seen.sum())) + 1, X[seen], None, new_id[obs_pt_a[keep]],
        np.array(obs_img)[keep], np.array(obs_idx)[keep],
    )  # fmt: skip
    return rec, R, t, X[seen], np.array(fwd)


@pytest.fixture(scope="module")
def scene():
    return forward_scene()


def test_points_seen_only_along_the_axes_are_not_determined(scene):
    """With the true geometry: the street points (radial planes through the common path line)
    are flagged undetermined, the wall points (sideways baseline) determined."""
    rec, R, t, X, fwd = scene
    problem = problem_from_model(Model.from_reconstruction(rec))
    pt, cam = problem.obs_point, problem.obs_cam
    n = np.bincount(pt, minlength=len(X))
    solved = n >= 3
    det, rel = determined_points(R, t[:, :2], X, cam, pt, problem.centred(), solved, 1.0)
    only_fwd = np.bincount(pt, ~fwd[cam], minlength=len(X)) == 0
    street = solved & only_fwd
    wall = solved & (np.bincount(pt, ~fwd[cam], minlength=len(X)) >= 3)
    assert street.sum() > 100 and wall.sum() > 50
    assert np.mean(~det[street]) > 0.8, np.median(rel[street])
    assert np.mean(det[wall]) > 0.6, np.median(rel[wall])
    assert np.median(rel[street]) > 3 * POINT_DETERMINED_RATIO > 3 * np.median(rel[wall])


def test_triangulation_with_full_cameras_recovers_forward_points(scene):
    """The full cameras determine what the radial ones do not: noise-free rays of the true
    cameras give the true street points; a point behind a camera and rays at < 1 deg are
    refused."""
    rec, R, t, X, fwd = scene
    problem = problem_from_model(Model.from_reconstruction(rec))
    cams = {int(i): (rec.images[int(i)].camera, rec.images[int(i)].cam_from_world())
            for i in problem.image_ids}  # fmt: skip
    # Noise-free pixels through the true cameras.
    xy = np.zeros((problem.num_observations, 2))
    for k, iid in enumerate(problem.image_ids):
        m = problem.obs_cam == k
        c, pose = cams[int(iid)]
        Y = X[problem.obs_point[m]] @ pose.rotation.matrix().T + pose.translation
        xy[m] = np.asarray(c.img_from_cam(Y))
    use = np.ones(len(xy), bool)
    pts = np.arange(len(X))
    Xt, ok = triangulate_with_cameras(cams, problem.image_ids, problem.obs_cam,
                                      problem.obs_point, xy, use, pts, len(X), 4.0)  # fmt: skip
    only_fwd = np.bincount(problem.obs_point, ~fwd[problem.obs_cam], minlength=len(X)) == 0
    assert ok[only_fwd].mean() > 0.8
    assert np.max(np.linalg.norm(Xt[ok] - X[ok], axis=1)) < 1e-6
    # Two cameras 1 cm apart seeing a point 40 m away: < 1 deg, refused; behind: refused.
    c0 = pycolmap.Camera(model="SIMPLE_PINHOLE", width=W, height=H, params=[F, W / 2, H / 2])
    poses = {1: pycolmap.Rigid3d(), 2: pycolmap.Rigid3d(pycolmap.Rotation3d(), [-0.01, 0, 0])}
    two = {i: (c0, p) for i, p in poses.items()}
    Xq = np.array([[0.5, 0.2, 40.0], [0.5, 0.2, -5.0]])
    xq = []
    for i in (1, 2):
        Y = Xq @ poses[i].rotation.matrix().T + poses[i].translation
        xq.append(F * Y[:, :2] / Y[:, 2:3] + [W / 2, H / 2])
    xq = np.array([xq[0][0], xq[1][0], xq[0][1], xq[1][1]])
    _, okq = triangulate_with_cameras(two, np.array([1, 2]), np.array([0, 1, 0, 1]),
                                      np.array([0, 0, 1, 1]), xq, np.ones(4, bool),
                                      np.arange(2), 2, 4.0)  # fmt: skip
    assert not okq.any()
    _, okq = triangulate_with_cameras(two, np.array([1, 2]), np.array([0, 1]), np.array([0, 0]),
                                      xq[:2], np.ones(2, bool), np.arange(1), 1, 4.0,
                                      min_angle_deg=0.001)  # fmt: skip
    assert okq.all()  # the same rays pass with a smaller angle: the angle was the reason


def test_forward_motion_pipeline_against_truth(scene):
    """The whole known-rotation SfM on forward motion: the undetermined points are said, every
    camera is upgraded with a focal length within 10% of the truth, the written points are
    within 0.1 x the truth's std after a similarity, and >= 90% of the observations are kept."""
    rec, R, t, X, fwd = scene
    rng = np.random.default_rng(1)
    noisy = pycolmap.Reconstruction(rec)
    for fr in noisy.frames.values():  # garbage translations and points in the input
        fr.rig_from_world = pycolmap.Rigid3d(fr.rig_from_world.rotation, rng.normal(size=3))
    for p in noisy.points3D.values():
        p.xyz = rng.normal(size=3)
    model = Model.from_reconstruction(noisy)
    res = known_rotation_sfm(model, KnownRotationConfig(max_error=4.0, plots=False))
    assert any("not determined by their radial views" in w for w in res.stats["warnings"])
    assert res.stats["points"]["determined_radial"] < 0.8 * res.stats["points"]["solved"]
    out = res.reconstruction
    assert all(c["registered"] and c["upgraded"] for c in res.cameras)
    f = np.array([out.images[c["image_id"]].camera.mean_focal_length() for c in res.cameras])
    assert np.all(np.abs(f - F) / F < 0.1), f
    ids = sorted(out.points3D)
    est = np.array([out.points3D[i].xyz for i in ids])
    ref = X[np.array(ids) - 1]
    reg = similarity_registration(est, ref)  # paper 002's protocol: RANSAC, 0.1 x std
    # The reference: a bundle adjustment started from the truth. Forward motion leaves the far
    # street points uncertain in depth for full cameras too (~10% outside the threshold there).
    ref_rec = pycolmap.Reconstruction(rec)
    bundle_adjust(ref_rec, sorted(ref_rec.images), KnownRotationConfig(), R, np.array(
        sorted(ref_rec.images)))  # fmt: skip
    rids = sorted(ref_rec.points3D)
    best = similarity_registration(np.array([ref_rec.points3D[i].xyz for i in rids]),
                                   X[np.array(rids) - 1])  # fmt: skip
    assert reg.num_inliers / len(ids) > best.num_inliers / len(rids) - 0.1
    assert reg.num_inliers > 0.8 * len(ids), (reg.num_inliers, len(ids))
    # Observations kept: >= 95% of those of the points whose true rays span >= 1 deg (the
    # triangulation's minimum; a forward camera's rays to a point near the path do not).
    C = -np.einsum("iba,ib->ia", R, t)
    spread = []
    for pid, p in rec.points3D.items():
        d = X[pid - 1] - C[[e.image_id - 1 for e in p.track.elements]]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        spread.append((p.track.length(), np.degrees(np.arccos(np.clip(np.min(d @ d.T), -1, 1)))))
    determined = sum(n for n, a in spread if a >= 1.0)
    written = sum(p.track.length() for p in out.points3D.values())
    assert written >= 0.95 * determined, (written, determined)
    assert res.stats["reprojection_error_after_ba_px"]["mean"] < 1.0


def test_no_upgrade_says_the_points_are_not_determined(scene):
    """Without the upgrade the LP points are written as solved: the warning still says that most
    of them are not determined, and the result flags them (point_determined) against the truth:
    the flagged-determined ones lie close to the truth after a similarity, the others do not."""
    rec, R, t, X, fwd = scene
    model = Model.from_reconstruction(rec)
    res = known_rotation_sfm(
        model, KnownRotationConfig(max_error=4.0, plots=False, no_upgrade=True)
    )
    assert any("not determined by their radial views" in w for w in res.stats["warnings"])
    det = res.point_determined
    solved = res.lp.point_solved
    assert 10 < det.sum() < 0.5 * solved.sum()
    est, ref = res.radial_points[det], X[det]
    reg = similarity_registration(est, ref, threshold_factor=0.1 * np.std(X[solved], 0).mean()
                                  / np.std(ref, 0).mean())  # fmt: skip
    assert reg.num_inliers > 0.9 * det.sum()
    un = solved & ~det
    reg_un = similarity_registration(res.radial_points[un], X[un],
                                     threshold_factor=0.1 * np.std(X[solved], 0).mean()
                                     / np.std(X[un], 0).mean())  # fmt: skip
    assert reg_un.num_inliers < 0.7 * un.sum()


def test_final_bundle_adjustment_stops_at_its_function_tolerance(monkeypatch):
    """The final BA stops once an iteration lowers the cost by less than BA_FUNCTION_TOLERANCE
    (COLMAP's options, function tolerance 0, run every one of the 100 iterations): on a model
    with perturbed translations and points it converges in fewer iterations, to the cost of the
    100-iteration run (within 1e-4)."""
    import re

    import pycolmap

    from radsfm.known_rotation import bundle_adjust as kba
    from radsfm.synthetic import SyntheticOptions, make_synthetic_model

    synth = make_synthetic_model(
        SyntheticOptions(num_images=8, num_points=400, camera_model="RADIAL", noise_px=0.5,
                         shared_camera=False, seed=5)
    )  # fmt: skip
    rec = synth.reconstruction
    rng = np.random.default_rng(5)
    for frame in rec.frames.values():
        pose = frame.rig_from_world
        pose.translation = pose.translation + rng.normal(0, 0.02, 3)
        frame.rig_from_world = pose
    for p in rec.points3D.values():
        p.xyz = p.xyz + rng.normal(0, 0.02, 3)
    ids = sorted(rec.images)
    R = np.array([rec.images[i].cam_from_world().rotation.matrix() for i in ids])
    cfg = KnownRotationConfig()

    def run(tolerance):
        monkeypatch.setattr(kba, "BA_FUNCTION_TOLERANCE", tolerance)
        r = pycolmap.Reconstruction(rec)
        out = kba.bundle_adjust(r, ids, cfg, R, np.array(ids))
        its = int(re.search(r"Iterations: (\d+)", out["brief_report"]).group(1))
        return out, its

    tolerance = kba.BA_FUNCTION_TOLERANCE
    ref, ref_its = run(0.0)
    got, its = run(tolerance)
    assert "CONVERGENCE" in got["termination_type"] and its < ref_its
    assert got["final_cost"] <= ref["final_cost"] * (1 + 1e-4)
