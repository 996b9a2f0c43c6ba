"""Seeded synthetic COLMAP models with ground truth.

The scene follows the synthetic setup of paper 000 (Sec. 3): random pixels of
a reference camera ``P1 = [I | 0]`` are back-projected through the *true*
(distorted) camera to depths drawn uniformly from ``depth_range``; the other
cameras get random but feasible positions around the reference camera and look
at the scene. Every point is observed in every image in which its true,
noise-free projection lies inside the image and in front of the camera, and
points seen in fewer than two images are dropped.

Observations are generated with the TRUE camera (``pycolmap.Camera.img_from_cam``,
vectorised per image); the camera written in the model carries a relative error
on its distortion parameters, the written 3D points can carry noise, and a
fraction of the observations can be replaced by uniform random pixels. Poses
are exact.

The returned :class:`SyntheticModel` holds the noisy ``pycolmap.Reconstruction``
(what a user would get out of ``colmap mapper``) together with the ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pycolmap

from radsfm.geometry import look_at

__all__ = [
    "DEFAULT_DISTORTION",
    "SyntheticModel",
    "SyntheticOptions",
    "default_distortion",
    "make_synthetic_model",
]

# Strong, wide-angle / GoPro-like default distortion per model (extra params in
# COLMAP order, normalised coordinates). Chosen so that, with the default
# f = 1300 px on a 3000 x 3000 image (corner at r = 1.63 in normalised
# coordinates), the projection stays monotonic out to the image corners.
# Diagonal field of view at the defaults is given in the comments.
DEFAULT_DISTORTION: dict[str, tuple[float, ...]] = {
    "SIMPLE_PINHOLE": (),  # 117 deg
    "PINHOLE": (),  # 117 deg
    # k (a single negative k1 folds early; -0.04 keeps it monotonic): 125 deg
    "SIMPLE_RADIAL": (-0.04,),
    "RADIAL": (-0.25, 0.07),  # k1, k2: 121 deg
    "OPENCV": (-0.25, 0.07, 2e-4, -1e-4),  # k1, k2, p1, p2: 121 deg
    # k1, k2, p1, p2, k3, k4, k5, k6 (rational): 127 deg
    "FULL_OPENCV": (-0.25, 0.07, 2e-4, -1e-4, 0.0, 0.1, 0.0, 0.0),
    "OPENCV_FISHEYE": (0.12, 0.02, -0.005, 0.001),  # k1..k4: 150 deg
    "SIMPLE_RADIAL_FISHEYE": (0.12,),  # k: 154 deg
    "RADIAL_FISHEYE": (0.12, 0.02),  # k1, k2: 149 deg
    "FOV": (0.8,),  # omega: 154 deg
    # k1, k2, p1, p2, k3, k4, sx1, sy1: 150 deg
    "THIN_PRISM_FISHEYE": (0.12, 0.02, 2e-4, -1e-4, -0.005, 0.001, 1e-4, -1e-4),
    # k0..k5, p0, p1, s0..s3: 150 deg
    "RAD_TAN_THIN_PRISM_FISHEYE": (
        0.12,
        0.02,
        -0.005,
        0.001,
        0.0,
        0.0,
        2e-4,
        -1e-4,
        1e-4,
        -1e-4,
        1e-4,
        -1e-4,
    ),
    "SIMPLE_DIVISION": (-0.3,),  # k (paper 000, GoPro Hero4 wide): 166 deg
    "DIVISION": (-0.3,),  # k: 166 deg
    "EUCM": (0.5, 1.0),  # alpha, beta: 157 deg
    "SIMPLE_FISHEYE": (),  # equidistant, 187 deg: corners beyond 85 deg unused
    "FISHEYE": (),
    "EQUIRECTANGULAR": (),
}

# Reference pixels whose ray is more than this far from the optical axis are
# not used to create points (z-depth is meaningless near/behind 90 deg).
_MAX_RAY_ANGLE_DEG = 85.0
# Tolerance (radians) of the projection / back-projection round trip used to
# reject projections that fold back into the image from outside the valid
# field of view of a distortion model.
_ROUND_TRIP_TOL_RAD = 1e-5


@dataclass(frozen=True)
class SyntheticOptions:
    num_images: int = 10
    num_points: int = 2000
    width: int = 3000
    height: int = 3000
    focal: float = 1300.0
    camera_model: str = "SIMPLE_DIVISION"  # any COLMAP model name pycolmap supports
    # Extra params of the TRUE camera (COLMAP order); None = DEFAULT_DISTORTION.
    distortion: tuple[float, ...] | None = None
    # Relative error on the distortion params of the camera WRITTEN in the model
    # (each extra param is multiplied by 1 +/- distortion_error, random sign).
    distortion_error: float = 0.05
    depth_range: tuple[float, float] = (2.0, 20.0)
    noise_px: float = 1.0  # Gaussian pixel noise std on observations
    # Fraction of observations replaced by uniform random pixels.
    outlier_ratio: float = 0.0
    # Std (scene units) of noise on the points3D xyz written in the model.
    point_init_noise: float = 0.0
    shared_camera: bool = True  # one camera for all images, or one per image
    seed: int = 0


@dataclass
class SyntheticModel:
    reconstruction: pycolmap.Reconstruction  # the noisy model
    points3D_true: dict[int, np.ndarray]  # point3D_id -> true xyz
    true_cameras: dict[int, pycolmap.Camera]  # camera_id -> TRUE camera
    outlier_observations: set[tuple[int, int]]  # (image_id, point2D_idx)
    # image_id -> true (= written) cam_from_world, for convenience.
    cams_from_world: dict[int, pycolmap.Rigid3d] = field(default_factory=dict)


def default_distortion(camera_model: str) -> tuple[float, ...]:
    """Default (true) extra params for ``camera_model``."""
    if camera_model not in DEFAULT_DISTORTION:
        raise ValueError(f"no default distortion for camera model {camera_model!r}")
    return DEFAULT_DISTORTION[camera_model]


def _make_camera(
    camera_id: int, options: SyntheticOptions, extra: tuple[float, ...]
) -> pycolmap.Camera:
    camera = pycolmap.Camera.create_from_model_name(
        camera_id, options.camera_model, float(options.focal), options.width, options.height
    )
    idxs = list(camera.extra_params_idxs())
    if len(extra) != len(idxs):
        raise ValueError(
            f"{options.camera_model} has {len(idxs)} extra params "
            f"({camera.params_info}), got distortion={tuple(extra)}"
        )
    if idxs:
        params = np.array(camera.params, dtype=np.float64)
        params[idxs] = extra
        camera.params = params
    if not camera.verify_params():
        raise ValueError(f"invalid camera params {list(camera.params)}")
    return camera


def _camera_poses(options: SyntheticOptions, rng: np.random.Generator) -> list[np.ndarray]:
    """3x4 cam_from_world matrices; the first is the reference [I | 0]."""
    d_min, d_max = options.depth_range
    d_mid = 0.5 * (d_min + d_max)
    # Baselines of the order of the near depth: triangulation angles of tens of
    # degrees for near points and a few degrees for far ones.
    radius = 1.25 * d_min
    poses = [np.hstack([np.eye(3), np.zeros((3, 1))])]
    for _ in range(1, options.num_images):
        center = np.array(
            [
                rng.uniform(-radius, radius),
                rng.uniform(-radius, radius),
                rng.uniform(-0.5 * d_min, 0.5 * d_min),
            ]
        )
        target = np.array([0.0, 0.0, d_mid]) + rng.normal(0.0, 0.15 * d_mid, size=3)
        roll = rng.uniform(-np.pi, np.pi)
        rot = look_at(center, target, roll=roll)
        poses.append(np.hstack([rot, (-rot @ center)[:, None]]))
    return poses


def _ray_angle_ok(cam_points: np.ndarray, camera: pycolmap.Camera, uv: np.ndarray) -> np.ndarray:
    """Round trip: the ray back-projected from uv must point along cam_points."""
    rays = camera.cam_ray_from_img(np.ascontiguousarray(uv))
    dirs = cam_points / np.linalg.norm(cam_points, axis=1, keepdims=True)
    cos = np.einsum("ij,ij->i", rays, dirs)
    with np.errstate(invalid="ignore"):
        return np.isfinite(cos) & (cos > np.cos(_ROUND_TRIP_TOL_RAD))


def _project(camera: pycolmap.Camera, cam_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) camera-frame points; returns uv (N, 2) and validity mask."""
    uv = camera.img_from_cam(np.ascontiguousarray(cam_points), True)
    valid = np.all(np.isfinite(uv), axis=1)
    if not camera.is_spherical():
        valid &= cam_points[:, 2] > 0
    valid &= (uv[:, 0] >= 0) & (uv[:, 0] < camera.width)
    valid &= (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    idx = np.flatnonzero(valid)
    if idx.size:
        ok = _ray_angle_ok(cam_points[idx], camera, uv[idx])
        valid[idx[~ok]] = False
    return uv, valid


def _sample_points(
    options: SyntheticOptions,
    camera: pycolmap.Camera,
    rng: np.random.Generator,
    num: int,
) -> np.ndarray:
    """Back-project uniform random pixels of the reference camera to depths."""
    d_min, d_max = options.depth_range
    chunks: list[np.ndarray] = []
    total = 0
    for _ in range(50):
        n = max(2 * (num - total), 1000)
        uv = np.column_stack([rng.uniform(0, options.width, n), rng.uniform(0, options.height, n)])
        depth = rng.uniform(d_min, d_max, n)
        rays = camera.cam_ray_from_img(uv)
        ok = np.all(np.isfinite(rays), axis=1)
        if camera.is_spherical():
            xyz = rays * depth[:, None]  # depth = distance along the ray
        else:
            ok &= rays[:, 2] > np.cos(np.deg2rad(_MAX_RAY_ANGLE_DEG))
            with np.errstate(divide="ignore", invalid="ignore"):
                xyz = rays / rays[:, 2:3] * depth[:, None]  # z-depth
        idx = np.flatnonzero(ok)
        if idx.size:
            # The projection must reproduce the sampled pixel.
            reproj = camera.img_from_cam(np.ascontiguousarray(xyz[idx]), False)
            err = np.linalg.norm(reproj - uv[idx], axis=1)
            good = np.isfinite(err) & (err < 1e-3)
            ok[idx[~good]] = False
        chunks.append(xyz[ok])
        total += int(ok.sum())
        if total >= num:
            break
    if total == 0:
        raise RuntimeError("could not back-project any pixel of the reference camera")
    return np.concatenate(chunks)[:num]


def make_synthetic_model(
    options: SyntheticOptions = SyntheticOptions(),  # noqa: B008 (frozen)
) -> SyntheticModel:
    """Build a seeded synthetic ``pycolmap.Reconstruction`` with ground truth."""
    if options.num_images < 2:
        raise ValueError("num_images must be >= 2")
    if not 0.0 <= options.outlier_ratio <= 1.0:
        raise ValueError("outlier_ratio must be in [0, 1]")
    d_min, d_max = options.depth_range
    if not 0 < d_min <= d_max:
        raise ValueError("depth_range must satisfy 0 < min <= max")

    rng = np.random.default_rng(options.seed)
    extra = tuple(
        float(v)
        for v in (
            default_distortion(options.camera_model)
            if options.distortion is None
            else options.distortion
        )
    )

    # --- cameras: true and written ---------------------------------------
    num_cams = 1 if options.shared_camera else options.num_images
    true_cameras: dict[int, pycolmap.Camera] = {}
    written_cameras: dict[int, pycolmap.Camera] = {}
    for cam_id in range(1, num_cams + 1):
        true_cameras[cam_id] = _make_camera(cam_id, options, extra)
        signs = rng.choice([-1.0, 1.0], size=len(extra))
        noisy = tuple(
            v * (1.0 + options.distortion_error * s) for v, s in zip(extra, signs, strict=False)
        )
        written_cameras[cam_id] = _make_camera(cam_id, options, noisy)
    image_cam = [1 if options.shared_camera else j + 1 for j in range(options.num_images)]

    # --- geometry ----------------------------------------------------------
    poses = _camera_poses(options, rng)
    xyz_true = _sample_points(options, true_cameras[image_cam[0]], rng, options.num_points)
    num_pts = xyz_true.shape[0]
    num_img = options.num_images

    # Noise-free projections and visibility in every image.
    uv_all = np.empty((num_img, num_pts, 2))
    vis = np.zeros((num_img, num_pts), dtype=bool)
    for j, pose in enumerate(poses):
        cam_pts = xyz_true @ pose[:, :3].T + pose[:, 3]
        uv_all[j], vis[j] = _project(true_cameras[image_cam[j]], cam_pts)
    # Pixel noise; an observation pushed out of the image is dropped.
    if options.noise_px > 0:
        uv_all += rng.normal(0.0, options.noise_px, size=uv_all.shape)
        vis &= (uv_all[..., 0] >= 0) & (uv_all[..., 0] < options.width)
        vis &= (uv_all[..., 1] >= 0) & (uv_all[..., 1] < options.height)

    keep = vis.sum(axis=0) >= 2
    xyz_true = xyz_true[keep]
    uv_all = uv_all[:, keep]
    vis = vis[:, keep]
    num_pts = xyz_true.shape[0]
    if num_pts == 0:
        raise RuntimeError("no point is seen in two images; check the options")

    # Outliers: a random subset of the observations get uniform random pixels.
    obs_img, obs_pt = np.nonzero(vis)  # image-major order
    num_obs = obs_img.size
    is_outlier = np.zeros(num_obs, dtype=bool)
    num_out = int(round(options.outlier_ratio * num_obs))
    if num_out:
        sel = rng.choice(num_obs, size=num_out, replace=False)
        is_outlier[sel] = True
        uv_all[obs_img[sel], obs_pt[sel]] = np.column_stack(
            [rng.uniform(0, options.width, num_out), rng.uniform(0, options.height, num_out)]
        )

    # point2D_idx: rank of the point among the points visible in its image.
    counts = vis.sum(axis=1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    obs_p2d = np.arange(num_obs) - np.repeat(starts, counts)

    xyz_written = xyz_true
    if options.point_init_noise > 0:
        xyz_written = xyz_true + rng.normal(0.0, options.point_init_noise, size=xyz_true.shape)

    # --- reconstruction ----------------------------------------------------
    rec = pycolmap.Reconstruction()
    for cam_id in sorted(written_cameras):
        rec.add_camera_with_trivial_rig(written_cameras[cam_id])
    cams_from_world: dict[int, pycolmap.Rigid3d] = {}
    for j in range(num_img):
        image_id = j + 1
        image = pycolmap.Image(
            name=f"image{image_id:05d}.png",
            keypoints=np.ascontiguousarray(uv_all[j, vis[j]]),
            camera_id=image_cam[j],
            image_id=image_id,
        )
        pose = pycolmap.Rigid3d(poses[j])
        rec.add_image_with_trivial_frame(image, pose)
        cams_from_world[image_id] = pose

    # Tracks, point-major: sort observations by point.
    order = np.argsort(obs_pt, kind="stable")
    track_img = (obs_img[order] + 1).tolist()
    track_p2d = obs_p2d[order].tolist()
    track_len = np.bincount(obs_pt, minlength=num_pts)
    bounds = np.concatenate([[0], np.cumsum(track_len)]).tolist()
    # Track.add_element(image_id, point2D_idx) is about 2x faster than building
    # TrackElement objects and passing a list to the Track constructor.
    Track = pycolmap.Track
    add_point3D = rec.add_point3D
    points3D_true: dict[int, np.ndarray] = {}
    for i, xyz in enumerate(xyz_written):
        track = Track()
        add = track.add_element
        for k in range(bounds[i], bounds[i + 1]):
            add(track_img[k], track_p2d[k])
        pid = add_point3D(xyz, track)
        points3D_true[pid] = xyz_true[i].copy()
    rec.update_point_3d_errors()

    outliers = {
        (int(a) + 1, int(b)) for a, b in zip(obs_img[is_outlier], obs_p2d[is_outlier], strict=False)
    }
    return SyntheticModel(
        reconstruction=rec,
        points3D_true=points3D_true,
        true_cameras=true_cameras,
        outlier_observations=outliers,
        cams_from_world=cams_from_world,
    )
