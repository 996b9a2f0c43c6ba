"""The core's COLMAP binary files (io/colmap_binary.h): readers and writers against pycolmap's own
files, and the track consistency check (``_core.check_tracks`` through ``validate_tracks``) on
each kind of damage."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from radsfm import _core
from radsfm.io.bulk_write import write_images_bin
from radsfm.io.colmap import ModelError
from radsfm.io.validate import validate_tracks
from radsfm.synthetic import SyntheticOptions, make_synthetic_model


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    """A pycolmap-written model with unlinked points2D (outliers detached) and varied tracks."""
    rec = make_synthetic_model(
        SyntheticOptions(num_images=5, num_points=300, outlier_ratio=0.05, seed=7)
    ).reconstruction
    for pid in sorted(rec.points3D)[:20]:  # some points2D without a 3D point
        rec.delete_point3D(pid)
    d = tmp_path_factory.mktemp("model")
    rec.write_binary(str(d))
    return d


def test_read_then_write_gives_pycolmaps_bytes(model_dir, tmp_path):
    images = _core.read_images_bin(str(model_dir / "images.bin"))
    points = _core.read_points3D_bin(str(model_dir / "points3D.bin"))
    assert (images["point3D_ids"] < 0).any()  # the unlinked points2D are part of the test
    write_images_bin(tmp_path / "images.bin", images, images["point3D_ids"])
    _core.write_points3D_bin(
        str(tmp_path / "points3D.bin"),
        points["point3D_ids"],
        points["xyz"],
        points["rgb"],
        points["error"],
        points["track_offsets"],
        points["track_image_ids"],
        points["track_point2D_idxs"],
    )
    for name in ("images.bin", "points3D.bin"):
        assert (tmp_path / name).read_bytes() == (model_dir / name).read_bytes(), name


def test_points_written_with_masks_are_the_selected_records(model_dir, tmp_path):
    """keep_point / keep_obs against the same selection made on the read arrays."""
    p = _core.read_points3D_bin(str(model_dir / "points3D.bin"))
    rng = np.random.default_rng(0)
    n, m = len(p["point3D_ids"]), len(p["track_image_ids"])
    keep_point, keep_obs = rng.random(n) < 0.8, rng.random(m) < 0.7
    written = _core.write_points3D_bin(
        str(tmp_path / "points3D.bin"),
        p["point3D_ids"],
        p["xyz"],
        p["rgb"],
        p["error"],
        p["track_offsets"],
        p["track_image_ids"],
        p["track_point2D_idxs"],
        keep_point,
        keep_obs,
    )
    q = _core.read_points3D_bin(str(tmp_path / "points3D.bin"))
    assert written == keep_point.sum() == len(q["point3D_ids"])
    sel = np.flatnonzero(keep_point)
    assert np.array_equal(q["point3D_ids"], p["point3D_ids"][sel])
    assert np.array_equal(q["xyz"], p["xyz"][sel]) and np.array_equal(q["rgb"], p["rgb"][sel])
    off = p["track_offsets"]
    for k, i in enumerate(sel):
        want = [
            (p["track_image_ids"][o], p["track_point2D_idxs"][o])
            for o in range(off[i], off[i + 1])
            if keep_obs[o]
        ]
        o0, o1 = q["track_offsets"][k], q["track_offsets"][k + 1]
        got = list(zip(q["track_image_ids"][o0:o1], q["track_point2D_idxs"][o0:o1], strict=True))
        assert got == want


def test_skeleton_images_bin_is_read_by_pycolmap(model_dir, tmp_path):
    """images.bin without points2D (the skeleton read): pycolmap reads the same poses and names."""
    images = _core.read_images_bin(str(model_dir / "images.bin"))
    for name in ("cameras.bin", "rigs.bin", "frames.bin"):
        (tmp_path / name).write_bytes((model_dir / name).read_bytes())
    write_images_bin(tmp_path / "images.bin", images, None)
    (tmp_path / "points3D.bin").write_bytes(np.zeros(1, "<u8").tobytes())
    got, want = pycolmap.Reconstruction(str(tmp_path)), pycolmap.Reconstruction(str(model_dir))
    assert sorted(got.images) == sorted(want.images)
    for i, im in want.images.items():
        assert got.images[i].name == im.name and got.images[i].num_points2D() == 0
        assert np.array_equal(got.images[i].cam_from_world().matrix(), im.cam_from_world().matrix())


def test_truncated_file_is_a_clear_error(model_dir, tmp_path):
    data = (model_dir / "images.bin").read_bytes()
    (tmp_path / "images.bin").write_bytes(data[: len(data) // 2])
    with pytest.raises(RuntimeError, match="truncated or corrupt"):
        _core.read_images_bin(str(tmp_path / "images.bin"))
    (tmp_path / "images.bin").write_bytes(data + b"\0")
    with pytest.raises(RuntimeError, match="trailing bytes"):
        _core.read_images_bin(str(tmp_path / "images.bin"))


def _arrays(model_dir):
    return (
        _core.read_images_bin(str(model_dir / "images.bin")),
        _core.read_points3D_bin(str(model_dir / "points3D.bin")),
    )


def _damage(images, points, kind):
    """One kind of damage at a known place; returns the words its message must hold."""
    off = points["track_offsets"]
    k = int(off[3]) + 1  # an element of the fourth point's track
    pid = int(points["point3D_ids"][3])
    if kind == "non_finite":
        points["xyz"][3, 1] = np.inf
        return (f"point3D {pid} has non-finite", "1 point(s)")
    if kind == "unknown_image":
        points["track_image_ids"][k] = 999
        return (f"point3D {pid} is observed in image 999", "not in the model")
    if kind == "point2D_out_of_range":
        points["track_point2D_idxs"][k] = 10**6
        return (f"point3D {pid} refers to point2D 1000000", "which has only")
    if kind == "listed_twice":
        points["track_image_ids"][k + 1] = points["track_image_ids"][k]
        points["track_point2D_idxs"][k + 1] = points["track_point2D_idxs"][k]
        return (f"point3D {pid} lists the observation", "twice")
    if kind == "wrong_link":
        row = int(np.flatnonzero(images["image_ids"] == points["track_image_ids"][k])[0])
        slot = images["points2D_offsets"][row] + points["track_point2D_idxs"][k]
        images["point3D_ids"][slot] = -1
        return (f"point3D {pid} lists (image", "links no 3D point")
    raise AssertionError(kind)


@pytest.mark.parametrize(
    "kind", ["non_finite", "unknown_image", "point2D_out_of_range", "listed_twice", "wrong_link"]
)
def test_each_kind_of_track_damage_is_named(model_dir, kind):
    images, points = _arrays(model_dir)
    validate_tracks(images, points, model_dir)  # consistent as written
    words = _damage(images, points, kind)
    with pytest.raises(ModelError) as e:
        validate_tracks(images, points, model_dir)
    for w in words:
        assert w in str(e.value), str(e.value)
