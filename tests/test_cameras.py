"""COLMAP camera models in C++ (radsfm._core / radsfm.cameras) against pycolmap 4.2.1.

Ground truth: random rays covering the whole image (up to the edge of the image or a fold of the
lens model, found with pycolmap alone), projected with pycolmap.
"""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from radsfm import _core
from radsfm import cameras as rc

FISHEYE = {
    "OPENCV_FISHEYE",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "THIN_PRISM_FISHEYE",
    "RAD_TAN_THIN_PRISM_FISHEYE",
    "SIMPLE_FISHEYE",
    "FISHEYE",
}
SINGLE_FOCAL = {
    "SIMPLE_PINHOLE",
    "SIMPLE_RADIAL",
    "RADIAL",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "SIMPLE_DIVISION",
    "SIMPLE_FISHEYE",
}
ALL_MODELS = (
    "SIMPLE_PINHOLE",
    "PINHOLE",
    "SIMPLE_RADIAL",
    "RADIAL",
    "OPENCV",
    "OPENCV_FISHEYE",
    "FULL_OPENCV",
    "FOV",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "THIN_PRISM_FISHEYE",
    "RAD_TAN_THIN_PRISM_FISHEYE",
    "SIMPLE_DIVISION",
    "DIVISION",
    "SIMPLE_FISHEYE",
    "FISHEYE",
)

# Strong, realistic presets: (width, height, params).
STRONG = {
    "SIMPLE_PINHOLE": (1600, 1200, [1000, 800, 600]),
    "PINHOLE": (1600, 1200, [1000, 1012, 805, 597]),
    "SIMPLE_RADIAL": (1600, 1200, [1000, 800, 600, -0.3]),  # fold inside the image
    "RADIAL": (1600, 1200, [1000, 800, 600, -0.35, 0.08]),
    "OPENCV": (4032, 3024, [2600, 2605, 2016, 1512, -0.32, 0.12, 0.0009, -0.0007]),  # phone wide
    "OPENCV_FISHEYE": (2704, 2028, [1180, 1178, 1352, 1014, 0.045, -0.012, 0.004, -0.0007]),
    "FULL_OPENCV": (1600, 1200, [900, 902, 800, 600, 0.8, 0.1, 1e-3, -8e-4, 0.0, 1.1, 0.3, 0.01]),
    "FOV": (1600, 1200, [600, 601, 800, 600, 1.2]),  # corners beyond the model's field of view
    "SIMPLE_RADIAL_FISHEYE": (1600, 1200, [560, 800, 600, 0.06]),
    "RADIAL_FISHEYE": (1600, 1200, [560, 800, 600, 0.06, -0.01]),
    "THIN_PRISM_FISHEYE": (
        1600,
        1200,
        [560, 561, 800, 600, 0.05, -0.01, 5e-4, -3e-4, 2e-3, -4e-4, 8e-4, -6e-4],
    ),
    "RAD_TAN_THIN_PRISM_FISHEYE": (
        1408,
        1408,
        [
            610,
            610.5,
            704,
            703,
            -0.03,
            0.1,
            -0.07,
            0.015,
            0.002,
            -8e-4,
            3e-4,
            -2e-4,
            1e-3,
            -4e-4,
            6e-4,
            2e-4,
        ],
    ),  # Aria-like
    "SIMPLE_DIVISION": (1600, 1200, [1000, 800, 600, -0.3]),
    "DIVISION": (1600, 1200, [1000, 995, 800, 600, 0.2]),
    "SIMPLE_FISHEYE": (1600, 1200, [520, 800, 600]),
    "FISHEYE": (1600, 1200, [520, 522, 800, 600]),
}


def random_params(name: str, rng: np.random.Generator):
    u = rng.uniform
    w, h = 1600, 1200
    f = u(480, 640) if name in FISHEYE else u(900, 1400)
    focal = [f] if name in SINGLE_FOCAL else [f, f * u(0.99, 1.01)]
    pp = [w / 2 + u(-20, 20), h / 2 + u(-20, 20)]

    def tang():
        return list(u(-1e-3, 1e-3, 2))

    extra = {
        "SIMPLE_PINHOLE": [],
        "PINHOLE": [],
        "SIMPLE_RADIAL": [u(-0.2, 0.1)],
        "RADIAL": [u(-0.25, 0.05), u(0.0, 0.1)],
        "OPENCV": [u(-0.3, -0.05), u(0.0, 0.1)] + tang(),
        "OPENCV_FISHEYE": list(u(-0.05, 0.05, 2)) + list(u(-0.005, 0.005, 2)),
        "FULL_OPENCV": [u(-0.3, -0.05), u(0.0, 0.1)]
        + tang()
        + [u(-0.02, 0.02), u(-0.1, 0.1), u(0.0, 0.05), u(-0.01, 0.01)],
        "FOV": [u(0.4, 1.0)],
        "SIMPLE_RADIAL_FISHEYE": [u(-0.05, 0.05)],
        "RADIAL_FISHEYE": [u(-0.05, 0.05), u(-0.01, 0.01)],
        "THIN_PRISM_FISHEYE": [u(-0.05, 0.05), u(-0.01, 0.01)]
        + tang()
        + [u(-0.005, 0.005), u(-0.001, 0.001)]
        + tang(),
        "RAD_TAN_THIN_PRISM_FISHEYE": list(u(-0.03, 0.03, 6) / 3.0 ** np.arange(6))
        + tang()
        + tang()
        + tang(),
        "SIMPLE_DIVISION": [u(-0.3, 0.15)],
        "DIVISION": [u(-0.3, 0.15)],
        "SIMPLE_FISHEYE": [],
        "FISHEYE": [],
    }[name]
    return w, h, focal + pp + extra


def make_camera(name, w, h, params):
    cam = pycolmap.Camera.create_from_model_id(
        1, getattr(pycolmap.CameraModelId, name), 500.0, w, h
    )
    cam.params = list(map(float, params))
    return cam


def cameras_for(name):
    rng = np.random.default_rng(ALL_MODELS.index(name) + 7)
    out = [make_camera(name, *STRONG[name])]
    for _ in range(2):
        out.append(make_camera(name, *random_params(name, rng)))
    return out


def ground_truth(cam, rng, n=2000):
    """Random normalised uv whose projections cover the image, restricted to the invertible part
    of the model (march outwards along 72 azimuths until leaving the image or a fold)."""
    theta = np.linspace(0.0, np.deg2rad(89.0), 1500)
    phis = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    pp = np.array([cam.principal_point_x, cam.principal_point_y])
    lim = np.empty(phis.size)
    for j, phi in enumerate(phis):
        uv = np.tan(theta)[:, None] * np.array([np.cos(phi), np.sin(phi)])
        px = cam.img_from_cam(np.c_[uv, np.ones(len(uv))])
        inside = np.all(np.isfinite(px), axis=1) & (px[:, 0] >= 0) & (px[:, 1] >= 0)
        inside &= (px[:, 0] <= cam.width) & (px[:, 1] <= cam.height)
        rad = np.linalg.norm(px - pp, axis=1)
        ok = inside & np.r_[True, np.diff(rad) > 0]
        stop = np.argmin(ok) if not ok.all() else len(ok)
        lim[j] = theta[max(stop - 1, 1)]
    phi = rng.uniform(0.0, 2 * np.pi, n)
    j = np.floor(phi / (2 * np.pi) * len(phis)).astype(int) % len(phis)
    th_max = np.minimum(lim[j], lim[(j + 1) % len(phis)]) * 0.995
    th = th_max * np.sqrt(rng.uniform(0.0, 1.0, n))
    return np.tan(th)[:, None] * np.c_[np.cos(phi), np.sin(phi)]


def core_args(cam):
    return int(cam.model), cam.width, cam.height, np.asarray(cam.params, dtype=np.float64)


def rel_err(a, b, axis=-1):
    return np.linalg.norm(a - b, axis=axis) / np.maximum(np.linalg.norm(b, axis=axis), 1.0)


CASES = [(name, i) for name in ALL_MODELS for i in range(3)]


@pytest.fixture(scope="module")
def data():
    cache = {}

    def get(name, i):
        if (name, i) not in cache:
            cam = cameras_for(name)[i]
            rng = np.random.default_rng(1000 * ALL_MODELS.index(name) + i)
            uv = ground_truth(cam, rng)
            z = rng.uniform(0.5, 20.0, len(uv))
            pts = np.c_[uv, np.ones(len(uv))] * z[:, None]
            cache[name, i] = (cam, uv, pts)
        return cache[name, i]

    return get


def test_supported_models_list():
    assert rc.SUPPORTED_MODELS == ALL_MODELS
    for name in ALL_MODELS:
        mid = int(getattr(pycolmap.CameraModelId, name))
        assert _core.camera_model_supported(mid)
        assert _core.camera_model_name(mid) == name
        cam = pycolmap.Camera.create_from_model_id(1, mid, 100.0, 10, 10)
        assert _core.camera_num_params(mid) == len(cam.params)


@pytest.mark.parametrize("name,i", CASES)
def test_img_from_cam_matches_pycolmap(data, name, i):
    cam, uv, pts = data(name, i)
    ref = cam.img_from_cam(pts)
    assert np.isfinite(ref).all()
    px, valid = rc.img_from_cam(cam, pts)
    assert valid.all()
    assert rel_err(px, ref).max() <= 1e-9
    # also straight from uv, and over the whole image
    px2, valid2 = rc.img_from_cam_uv(cam, uv)
    assert valid2.all() and rel_err(px2, ref).max() <= 1e-9
    assert np.ptp(px[:, 0]) > 0.6 * cam.width and np.ptp(px[:, 1]) > 0.6 * cam.height


@pytest.mark.parametrize("name,i", CASES)
def test_cam_from_img_matches_pycolmap_and_ground_truth(data, name, i):
    cam, uv_gt, pts = data(name, i)
    px = cam.img_from_cam(pts)
    uv, valid = rc.cam_from_img(cam, px)
    assert valid.all()
    err = rel_err(uv, uv_gt)
    assert err.max() <= 1e-9 and np.median(err) <= 1e-14
    ref = cam.cam_from_img(px)
    ref_err = rel_err(ref, uv_gt)
    converged = np.isfinite(ref).all(axis=1) & (ref_err <= 1e-9)
    assert converged.mean() >= 0.97
    assert rel_err(uv[converged], ref[converged]).max() <= 1e-9
    # at least as accurate as COLMAP's undistortion
    assert err.max() <= max(np.nanmax(ref_err), 1e-13)


@pytest.mark.parametrize("name,i", CASES)
def test_round_trip_pixels(data, name, i):
    cam, uv_gt, pts = data(name, i)
    px = cam.img_from_cam(pts)
    uv, valid = rc.cam_from_img(cam, px)
    px2, valid2 = rc.img_from_cam_uv(cam, uv)
    assert valid.all() and valid2.all()
    assert np.abs(px2 - px).max() <= 1e-8
    # uniformly random pixels: wherever we unproject, reprojection gives the pixel back
    rng = np.random.default_rng(5)
    q = rng.uniform([0, 0], [cam.width, cam.height], (3000, 2))
    uv, valid = rc.cam_from_img(cam, q)
    assert valid.mean() > 0.3  # the rest: beyond 90 degrees or a fold of the model
    assert np.isnan(uv[~valid]).all()
    q2, valid2 = rc.img_from_cam_uv(cam, uv[valid])
    assert valid2.all() and np.abs(q2 - q[valid]).max() <= 1e-8


def _fd(f, x, h):
    """Central differences of f: (N,k) -> (N,2) with per-column steps h (k,)."""
    cols = []
    for j in range(x.shape[1]):
        e = np.zeros(x.shape[1])
        e[j] = h[j]
        cols.append((f(x + e) - f(x - e)) / (2 * h[j]))
    return np.stack(cols, axis=2)


def _jac_close(J, Jfd, rtol=1e-6):
    num = np.linalg.norm((J - Jfd).reshape(len(J), -1), axis=1)
    den = np.linalg.norm(J.reshape(len(J), -1), axis=1)
    return (num <= rtol * den + 1e-12).all(), (num / den).max()


@pytest.mark.parametrize("name,i", CASES)
def test_jacobians_match_finite_differences(data, name, i):
    cam, uv, pts = data(name, i)
    uv, pts = uv[:400], pts[:400]

    px, J, valid = rc.img_from_cam_uv_jacobian(cam, uv)
    assert valid.all() and np.allclose(px, cam.img_from_cam(pts), rtol=0, atol=1e-8)
    Jfd = _fd(lambda x: rc.img_from_cam_uv(cam, x)[0], uv, np.full(2, 1e-6))
    ok, worst = _jac_close(J, Jfd)
    assert ok, worst

    px3, J3, valid3 = rc.img_from_cam_jacobian(cam, pts)
    assert valid3.all() and np.abs(px3 - px).max() <= 1e-8
    h = 1e-6 * np.abs(pts).max(axis=0)
    ok, worst = _jac_close(J3, _fd(lambda x: rc.img_from_cam(cam, x)[0], pts, h))
    assert ok, worst

    uvi, Ji, validi = rc.cam_from_img_jacobian(cam, px)
    assert validi.all() and rel_err(uvi, uv).max() <= 1e-9
    ok, worst = _jac_close(Ji, _fd(lambda x: rc.cam_from_img(cam, x)[0], px, np.full(2, 3e-5)))
    assert ok, worst
    assert np.abs(Ji @ J - np.eye(2)).max() <= 1e-9

    mid, w, hh, params = core_args(cam)
    pxp, Jp, validp = rc.params_jacobian(cam, uv)
    assert validp.all() and Jp.shape == (len(uv), 2, len(params))
    assert np.abs(pxp - px).max() <= 1e-8
    cols = []
    for j in range(len(params)):
        step = 1e-6 * max(abs(params[j]), 1.0)
        pp, pm = params.copy(), params.copy()
        pp[j] += step
        pm[j] -= step
        cols.append(
            (
                _core.camera_img_from_cam_uv(mid, w, hh, pp, uv)[0]
                - _core.camera_img_from_cam_uv(mid, w, hh, pm, uv)[0]
            )
            / (2 * step)
        )
    ok, worst = _jac_close(Jp, np.stack(cols, axis=2))
    assert ok, worst


@pytest.mark.parametrize("name", ALL_MODELS)
def test_principal_point_and_cheirality(name):
    cam = cameras_for(name)[1]
    mid, w, h, params = core_args(cam)
    pp = np.array([[cam.principal_point_x, cam.principal_point_y]])
    uv, valid = rc.cam_from_img(cam, pp)
    assert valid.all() and np.abs(uv).max() <= 1e-15
    pts = np.array([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1e-13], [0.3, -0.2, 1.0]])
    px, valid = rc.img_from_cam(cam, pts)
    assert valid.tolist() == [False, False, False, True]
    assert np.isnan(px[:3]).all() and np.isfinite(px[3]).all()
    if "DIVISION" not in name:  # COLMAP does not check cheirality for the division models
        assert np.isnan(cam.img_from_cam(pts[:1])).all()


def test_fisheye_beyond_90_degrees_is_invalid():
    # COLMAP's CamFromImg returns angles >= pi/2 unscaled; there is no uv for them.
    cam = make_camera("SIMPLE_FISHEYE", 2000, 2000, [500, 1000, 1000])
    px = np.array([[1000 + 500 * 1.5, 1000], [1000 + 500 * 1.6, 1000], [1000 + 500 * 2.0, 1000]])
    uv, valid = rc.cam_from_img(cam, px)
    assert valid.tolist() == [True, False, False]
    assert np.isclose(uv[0, 0], np.tan(1.5), rtol=1e-14)
    assert np.isclose(cam.cam_from_img(px)[2, 0], 2.0)  # COLMAP's value
    # projection of points just in front of the camera reaches theta -> pi/2
    px, valid = rc.img_from_cam(cam, np.array([[1.0, 0.0, 1e-9]]))
    assert valid.all() and np.isclose(px[0, 0], 1000 + 500 * np.arctan2(1, 1e-9), rtol=1e-14)
    assert np.allclose(px, cam.img_from_cam(np.array([[1.0, 0.0, 1e-9]])), rtol=1e-12)


def test_division_domain_and_root():
    # k < 0: pixels with 1 + k rd^2 <= 0 have rays pointing backwards (COLMAP flips them).
    cam = make_camera("SIMPLE_DIVISION", 1600, 1200, [300, 800, 600, -0.3])
    px = np.array([[800 + 300 * 1.0, 600], [800 + 300 * 3.0, 600]])
    uv, valid = rc.cam_from_img(cam, px)
    assert valid.tolist() == [True, False]
    assert np.isclose(uv[0, 0], 1.0 / (1 - 0.3), rtol=1e-15)
    assert cam.cam_from_img(px)[1, 0] < 0  # COLMAP's flipped value
    # projection: the root 2 / (1 + sqrt(1 - 4 k rho^2)) for every depth
    pts = np.array([[1.0, 0.0, 1.0], [5.0, 0.0, 1.0], [100.0, 0.0, 1.0]])
    px, valid = rc.img_from_cam(cam, pts)
    assert valid.all() and rel_err(px, cam.img_from_cam(pts)).max() <= 1e-12
    # k > 0: beyond rd = 1 / sqrt(k) COLMAP's unprojection does not project back
    cam = make_camera("DIVISION", 1600, 1200, [300, 300, 800, 600, 0.3])
    px = np.array([[800 + 300 * 1.0, 600], [800 + 300 * 3.0, 600]])
    uv, valid = rc.cam_from_img(cam, px)
    assert valid.tolist() == [True, False]
    back = cam.img_from_cam(np.c_[cam.cam_from_img(px), np.ones(2)])
    assert np.allclose(back[0], px[0]) and not np.allclose(back[1], px[1])
    assert rc.img_from_cam(cam, np.array([[1.0, 0.0, 1.0]]))[1].tolist() == [False]  # disc < 0


def test_fov_small_omega_is_exact_inverse_of_colmap_projection():
    # For omega^2 < 1e-4 COLMAP's forward and closed-form inverse are not inverses of each other;
    # we reproduce the forward exactly and invert it exactly.
    cam = make_camera("FOV", 1600, 1200, [700, 700, 800, 600, 0.005])
    rng = np.random.default_rng(3)
    uv = rng.uniform(-1, 1, (500, 2))
    px = cam.img_from_cam(np.c_[uv, np.ones(len(uv))])
    ours, valid = rc.img_from_cam_uv(cam, uv)
    assert valid.all() and rel_err(ours, px).max() <= 1e-12
    back, valid = rc.cam_from_img(cam, px)
    assert valid.all() and rel_err(back, uv).max() <= 1e-13
    assert rel_err(cam.cam_from_img(px), uv).max() > 1e-6  # COLMAP's own inverse is off
    # beyond the field of view (rd * omega >= pi/2) unprojection fails
    cam = make_camera("FOV", 1600, 1200, [300, 300, 800, 600, 1.2])
    uv, valid = rc.cam_from_img(cam, np.array([[800 + 300 * 1.4, 600.0]]))
    assert not valid.any()


@pytest.mark.parametrize("name", ["EUCM", "EQUIRECTANGULAR"])
def test_unsupported_models(name):
    mid = int(getattr(pycolmap.CameraModelId, name))
    assert not _core.camera_model_supported(mid)
    assert _core.camera_num_params(mid) == -1
    assert _core.camera_model_name(mid) == "UNKNOWN"
    cam = pycolmap.Camera.create_from_model_id(7, mid, 500.0, 640, 480)
    with pytest.raises(ValueError, match="unsupported camera model"):
        _core.camera_img_from_cam(*core_args(cam), np.zeros((1, 3)))
    with pytest.raises(rc.UnsupportedCameraModelError, match=f"camera 7 .*{name}"):
        rc.img_from_cam(cam, np.zeros((1, 3)))
    with pytest.raises(rc.UnsupportedCameraModelError, match=f"camera 7 .*{name}"):
        rc.check_camera(cam)
    for bad in (-1, 18, 1000):
        assert not _core.camera_model_supported(bad)


def test_argument_validation():
    cam = cameras_for("OPENCV")[0]
    mid, w, h, params = core_args(cam)
    with pytest.raises(ValueError, match="OPENCV takes 8 params, got an array of 7"):
        _core.camera_img_from_cam(mid, w, h, params[:7], np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\), got \(2, 2\)"):
        _core.camera_img_from_cam(mid, w, h, params, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"pixels must have shape \(N, 2\)"):
        _core.camera_cam_from_img_jacobian(mid, w, h, params, np.zeros(4))
    with pytest.raises(ValueError, match=r"uv must have shape"):
        _core.camera_params_jacobian(mid, w, h, params, np.zeros((3, 3)))
    # empty input, float32 / non-contiguous input are fine
    px, valid = _core.camera_cam_from_img(mid, w, h, params, np.zeros((0, 2)))
    assert px.shape == (0, 2) and valid.shape == (0,) and valid.dtype == bool
    pts = np.asfortranarray(np.random.default_rng(0).uniform(0.1, 1, (5, 3)))
    a, _ = rc.img_from_cam(cam, pts.astype(np.float32))
    b, _ = rc.img_from_cam(cam, pts.astype(np.float32).astype(np.float64))
    assert np.array_equal(a, b)
    # a single point
    assert rc.img_from_cam(cam, np.array([0.1, 0.2, 1.0]))[0].shape == (1, 2)


def test_check_camera():
    cam = cameras_for("OPENCV")[0]
    cam.camera_id = 42
    rc.check_camera(cam)
    assert rc.model_id_of(cam) == 4

    def expect(mutate, pattern):
        c = cameras_for("OPENCV")[0]
        c.camera_id = 42
        mutate(c)
        with pytest.raises(rc.InvalidCameraError, match=pattern) as info:
            rc.check_camera(c)
        assert isinstance(info.value, ValueError) and "\n" not in str(info.value)
        assert "camera 42 (OPENCV)" in str(info.value)

    expect(lambda c: setattr(c, "params", [1.0, 2.0, 3.0]), "expected 8 params, got 3")
    expect(lambda c: setattr(c, "params", [1000, 1000, 800, 600, np.nan, 0, 0, 0]), "non-finite")
    expect(lambda c: setattr(c, "params", [1000, -1, 800, 600, 0, 0, 0, 0]), "focal length")
    expect(lambda c: setattr(c, "width", 0), "image size")
    cam = cameras_for("SIMPLE_RADIAL")[0]
    cam.params = [0.0, 800, 600, 0.0]
    with pytest.raises(rc.InvalidCameraError, match="focal length"):
        rc.check_camera(cam)


def test_fold_angle_against_closed_forms():
    """SIMPLE_RADIAL r_d = r (1 + k r^2) with k < 0 stops growing at r = 1 / sqrt(3 |k|), i.e. at
    atan of that from the axis; FULL_OPENCV with a negative k4 has a pole where its denominator
    1 + k4 r^2 vanishes (the radius jumps to minus infinity); a typical fisheye lens and a
    positive k grow throughout."""
    import pycolmap

    from radsfm.cameras import FOLD_SAMPLES, fold_angle

    step = np.radians(80.0) / (FOLD_SAMPLES - 1)
    cam = pycolmap.Camera.create_from_model_name(1, "SIMPLE_RADIAL", 300.0, 1000, 800)
    for k in (-0.2, -0.05):
        cam.params = [300.0, 500.0, 400.0, k]
        expected = np.arctan(1.0 / np.sqrt(3.0 * abs(k)))
        if expected < np.radians(80.0):
            got = fold_angle(cam, np.radians(80.0))  # the first sample past the peak
            assert got is not None and expected <= got <= expected + 2 * step
            assert fold_angle(cam, expected - 2 * step) is None  # only the observed field counts
        else:
            assert fold_angle(cam, np.radians(80.0)) is None
    cam.params = [300.0, 500.0, 400.0, 0.1]
    assert fold_angle(cam, np.radians(80.0)) is None
    full = pycolmap.Camera.create_from_model_name(1, "FULL_OPENCV", 300.0, 1000, 800)
    p = np.asarray(full.params, dtype=np.float64).copy()
    p[9] = -0.5  # k4: pole at r = sqrt(2), 54.7 deg
    full.params = p
    got = fold_angle(full, np.radians(80.0))
    assert got is not None and got <= np.arctan(np.sqrt(2.0)) + step
    fish = pycolmap.Camera.create_from_model_name(1, "OPENCV_FISHEYE", 300.0, 1000, 800)
    fish.params = [300.0, 300.0, 500.0, 400.0, -0.03, -0.02, 0.004, 0.0004]
    assert fold_angle(fish, np.radians(89.0)) is None
