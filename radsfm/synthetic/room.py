"""A wide-angle walk through a room, handed out as a broken reconstruction (``radsfm refine``).

The scene: a box room (``size`` metres, floor at z = 0), points scattered on its walls, floor
and ceiling; a camera walks a closed loop at eye height and looks ahead along the walk, turned
by a yaw that alternates left and right; every observation is the TRUE camera's projection
(default: one ~150-degree OPENCV_FISHEYE camera) plus Gaussian pixel noise, kept when inside
the image and less than ``max_ray_angle_deg`` off the optical axis; points seen in fewer than
``min_track`` images are dropped.

The handed-out model is what a badly initialised ``colmap mapper`` run may leave: one camera of
``handed_model`` (SIMPLE_RADIAL) at ``focal_factor`` x the true focal with zero distortion,
rotations perturbed by ``rotation_noise_deg``, centres by ``center_noise`` metres and points by
``point_noise`` metres (Gaussian, per axis for translations, about a random axis for rotations).
``RoomScene`` keeps the truth beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pycolmap

from radsfm.geometry import look_at, rotation_from_vector


@dataclass(frozen=True)
class RoomOptions:
    num_images: int = 60
    num_points: int = 4000
    size: tuple[float, float, float] = (10.0, 8.0, 3.0)  # x, y, z (m)
    width: int = 1600
    height: int = 1200
    focal: float = 420.0
    camera_model: str = "OPENCV_FISHEYE"
    distortion: tuple[float, ...] = (0.05, 0.01, -0.004, 0.0008)  # ~150 deg diagonal
    noise_px: float = 0.5
    max_ray_angle_deg: float = 80.0
    min_track: int = 3
    handed_model: str = "SIMPLE_RADIAL"
    focal_factor: float = 1.4
    rotation_noise_deg: float = 8.0
    center_noise: float = 1.0
    point_noise: float = 1.0
    seed: int = 0


@dataclass
class RoomScene:
    reconstruction: pycolmap.Reconstruction  # as handed out
    true_camera: pycolmap.Camera
    true_poses: dict[int, np.ndarray]  # image id -> (3, 4) cam_from_world
    true_points: dict[int, np.ndarray]  # point3D id -> xyz
    options: RoomOptions = field(default_factory=RoomOptions)


def _room_points(rng: np.random.Generator, n: int, size) -> np.ndarray:
    """n points uniformly on the six faces of the box [0, sx] x [0, sy] x [0, sz], by area."""
    sx, sy, sz = size
    areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
    face = rng.choice(6, size=n, p=areas / areas.sum())
    u, v = rng.uniform(size=n), rng.uniform(size=n)
    P = np.empty((n, 3))
    for k, (fixed_axis, value) in enumerate([(0, 0), (0, sx), (1, 0), (1, sy), (2, 0), (2, sz)]):
        m = face == k
        free = [a for a in range(3) if a != fixed_axis]
        P[m, fixed_axis] = value
        P[m, free[0]] = u[m] * size[free[0]]
        P[m, free[1]] = v[m] * size[free[1]]
    return P


def _walk(opts: RoomOptions) -> list[np.ndarray]:
    """cam_from_world (3, 4) along an ellipse at 1.5 m, 1.5 m from the walls."""
    sx, sy, _ = opts.size
    c0 = np.array([sx / 2, sy / 2, 1.5])
    a, b = sx / 2 - 1.5, sy / 2 - 1.5
    poses = []
    for k in range(opts.num_images):
        s = 2 * np.pi * k / opts.num_images
        center = c0 + np.array([a * np.cos(s), b * np.sin(s), 0.0])
        ahead = np.array([-a * np.sin(s), b * np.cos(s), 0.0])
        ahead /= np.linalg.norm(ahead)
        yaw = np.radians(35.0) * (1 if k % 2 else -1)
        c, si = np.cos(yaw), np.sin(yaw)
        view = np.array([c * ahead[0] - si * ahead[1], si * ahead[0] + c * ahead[1], 0.0])
        R = look_at(center, center + view, up=(0.0, 0.0, -1.0))
        poses.append(np.hstack([R, (-R @ center)[:, None]]))
    return poses


def make_room_scene(opts: RoomOptions = RoomOptions()) -> RoomScene:  # noqa: B008 (frozen)
    """The scene and its handed-out model (module docstring)."""
    rng = np.random.default_rng(opts.seed)
    cam = pycolmap.Camera.create_from_model_name(
        1, opts.camera_model, float(opts.focal), opts.width, opts.height
    )
    p = np.asarray(cam.params, dtype=np.float64)
    p[list(cam.extra_params_idxs())] = opts.distortion
    cam.params = p
    X = _room_points(rng, opts.num_points, opts.size)
    poses = _walk(opts)
    cos_max = np.cos(np.radians(opts.max_ray_angle_deg))
    uv = np.full((len(poses), len(X), 2), np.nan)
    vis = np.zeros((len(poses), len(X)), dtype=bool)
    for j, P in enumerate(poses):
        Xc = X @ P[:, :3].T + P[:, 3]
        ok = Xc[:, 2] > cos_max * np.linalg.norm(Xc, axis=1)
        px = np.asarray(cam.img_from_cam(np.ascontiguousarray(Xc[ok])), dtype=np.float64)
        px += rng.normal(scale=opts.noise_px, size=px.shape)
        inside = (px[:, 0] >= 0) & (px[:, 0] < opts.width) & (px[:, 1] >= 0)
        inside &= px[:, 1] < opts.height
        idx = np.flatnonzero(ok)[inside]
        uv[j, idx], vis[j, idx] = px[inside], True
    keep = vis.sum(axis=0) >= opts.min_track
    X, uv, vis = X[keep], uv[:, keep], vis[:, keep]

    handed = pycolmap.Camera.create_from_model_name(
        1, opts.handed_model, float(opts.focal * opts.focal_factor), opts.width, opts.height
    )
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(handed)
    true_poses: dict[int, np.ndarray] = {}
    p2d_index = np.full(vis.shape, -1, dtype=np.int64)
    for j, P in enumerate(poses):
        iid = j + 1
        true_poses[iid] = P
        idx = np.flatnonzero(vis[j])
        p2d_index[j, idx] = np.arange(len(idx))
        axis = rng.normal(size=3)
        dR = rotation_from_vector(axis / np.linalg.norm(axis) * np.radians(opts.rotation_noise_deg))
        R = dR @ P[:, :3]
        center = -P[:, :3].T @ P[:, 3] + rng.normal(scale=opts.center_noise, size=3)
        image = pycolmap.Image(
            name=f"room{iid:04d}.png",
            keypoints=np.ascontiguousarray(uv[j, idx]),
            camera_id=1,
            image_id=iid,
        )
        rec.add_image_with_trivial_frame(
            image, pycolmap.Rigid3d(pycolmap.Rotation3d(R), -R @ center)
        )
    true_points: dict[int, np.ndarray] = {}
    X_handed = X + rng.normal(scale=opts.point_noise, size=X.shape)
    for k in range(len(X)):
        track = pycolmap.Track()
        for jj in np.flatnonzero(vis[:, k]):
            track.add_element(int(jj) + 1, int(p2d_index[jj, k]))
        pid = rec.add_point3D(X_handed[k], track)
        true_points[int(pid)] = X[k]
    rec.update_point_3d_errors()
    return RoomScene(rec, cam, true_poses, true_points, opts)
