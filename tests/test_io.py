"""radsfm.io.colmap: bulk arrays against pycolmap's per-observation API, COLMAP 3.x models, atomic
output folders and the INPUT/OUTPUT checks."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pycolmap
import pytest

from radsfm.io.colmap import (
    Model,
    ModelError,
    apply_points,
    check_model,
    extract_arrays,
    read_model,
)
from radsfm.io.output import atomic_output_dir, check_output


def reference_arrays(rec: pycolmap.Reconstruction, point_ids) -> dict[str, np.ndarray]:
    """The tracks of ``point_ids`` read one observation at a time through pycolmap's Python API."""
    xy_of_image = {
        i: np.array([p.xy for p in im.points2D]).reshape(-1, 2) for i, im in rec.images.items()
    }
    xyz, lengths, img, p2d, xy = [], [], [], [], []
    for pid in point_ids:
        pt = rec.points3D[int(pid)]
        xyz.append(pt.xyz)
        elements = pt.track.elements
        lengths.append(len(elements))
        for el in elements:
            img.append(el.image_id)
            p2d.append(el.point2D_idx)
            xy.append(xy_of_image[el.image_id][el.point2D_idx])
    return {
        "xyz": np.array(xyz),
        "offsets": np.concatenate([[0], np.cumsum(lengths)]),
        "image_ids": np.array(img),
        "point2D_idxs": np.array(p2d),
        "xy": np.array(xy),
    }


def assert_arrays_match_pycolmap(model: Model) -> None:
    rec = model.reconstruction
    views, tracks = extract_arrays(model)

    # Views: every registered image, sorted, with its camera and pose.
    reg = sorted(i for i, im in rec.images.items() if im.has_pose)
    np.testing.assert_array_equal(views.image_ids, reg)
    np.testing.assert_array_equal(views.camera_ids, sorted(rec.cameras.keys()))
    for k, c in enumerate(views.camera_ids):
        cam = rec.cameras[int(c)]
        assert views.model_ids[k] == int(cam.model)
        assert (views.widths[k], views.heights[k]) == (cam.width, cam.height)
        p = np.asarray(cam.params)
        np.testing.assert_array_equal(views.params[k, : len(p)], p)
        assert not views.params[k, len(p) :].any()
    for k, i in enumerate(views.image_ids):
        im = rec.images[int(i)]
        assert views.camera_ids[views.image_camera[k]] == im.camera_id
        m = im.cam_from_world().matrix()
        np.testing.assert_allclose(views.R[k], m[:, :3], rtol=0, atol=1e-15)
        np.testing.assert_allclose(views.t[k], m[:, 3], rtol=0, atol=1e-12)

    # Tracks: the same points, positions, track order and pixels as pycolmap.
    assert tracks.num_tracks == rec.num_points3D()
    assert sorted(tracks.point3D_ids.tolist()) == sorted(rec.points3D.keys())
    assert len(set(tracks.point3D_ids.tolist())) == tracks.num_tracks
    ref = reference_arrays(rec, tracks.point3D_ids)
    np.testing.assert_array_equal(tracks.xyz, ref["xyz"])
    np.testing.assert_array_equal(tracks.offsets, ref["offsets"])
    np.testing.assert_array_equal(tracks.obs_image_ids, ref["image_ids"])
    np.testing.assert_array_equal(tracks.obs_point2D_idxs, ref["point2D_idxs"])
    np.testing.assert_array_equal(views.image_ids[tracks.obs_image_index], ref["image_ids"])
    np.testing.assert_array_equal(tracks.obs_xy, ref["xy"])
    assert len(tracks.obs_xy) == rec.compute_num_observations()
    assert tracks.obs_image_index.dtype == np.int32
    assert tracks.obs_xy.flags.c_contiguous


@pytest.mark.parametrize("fmt", ["bin", "txt"])
def test_extract_arrays_synthetic_from_disk(small_model_dir, fmt):
    model = read_model(small_model_dir(fmt))
    assert model.format == fmt
    assert_arrays_match_pycolmap(model)


def test_extract_arrays_synthetic_in_memory(make_rec):
    rec = make_rec(shared_camera=False, seed=5)
    assert rec.num_cameras() == 5
    assert_arrays_match_pycolmap(Model.from_reconstruction(rec))


def test_extract_arrays_real_model_binary(sacre_coeur):
    model = read_model(sacre_coeur)
    assert model.format == "bin"
    assert model.reconstruction.num_points3D() > 1000
    assert_arrays_match_pycolmap(model)


def test_extract_arrays_real_model_text(sacre_coeur, tmp_path):
    txt = tmp_path / "txt"
    txt.mkdir()
    pycolmap.Reconstruction(str(sacre_coeur)).write_text(str(txt))
    model = read_model(txt)
    assert model.format == "txt"
    assert_arrays_match_pycolmap(model)
    # Same tracks as from the binary files (text keeps 17 significant digits: exact doubles).
    _, from_bin = extract_arrays(read_model(sacre_coeur))
    _, from_txt = extract_arrays(model)
    order_b, order_t = np.argsort(from_bin.point3D_ids), np.argsort(from_txt.point3D_ids)
    np.testing.assert_array_equal(from_bin.xyz[order_b], from_txt.xyz[order_t])
    np.testing.assert_array_equal(from_bin.track_lengths[order_b], from_txt.track_lengths[order_t])


def test_real_model_passes_check_model(sacre_coeur):
    assert check_model(read_model(sacre_coeur).reconstruction) == []


# --- COLMAP 3.x models (no rigs / frames) --------------------------------------------------------


@pytest.mark.parametrize("fmt", ["txt", "bin"])
def test_colmap3_model_without_rigs_and_frames(tmp_path, small_rec, write_model, fmt):
    """pycolmap 4.2.1 reads a 3.x model (cameras, images with poses, points3D only) by creating a
    trivial rig per camera and a frame per image; images.{txt,bin} are unchanged between 3.x and
    4.x, so removing rigs/frames from a 4.x model written by pycolmap gives a 3.x model."""
    d = write_model(small_rec, tmp_path / "colmap3", fmt)
    (d / f"rigs.{fmt}").unlink()
    (d / f"frames.{fmt}").unlink()
    model = read_model(d)
    rec = model.reconstruction
    assert rec.num_reg_images() == small_rec.num_reg_images()
    assert rec.num_frames() == small_rec.num_images()
    assert rec.num_points3D() == small_rec.num_points3D()
    for i, im in small_rec.images.items():
        np.testing.assert_allclose(
            rec.images[i].cam_from_world().matrix(), im.cam_from_world().matrix(), atol=1e-12
        )
    assert_arrays_match_pycolmap(model)


def test_only_one_of_rigs_and_frames_is_an_error(tmp_path, small_rec, write_model):
    for fmt in ("bin", "txt"):
        for gone, missing in (("frames", "frames"), ("rigs", "rigs")):
            d = write_model(small_rec, tmp_path / f"{fmt}-{gone}", fmt)
            (d / f"{gone}.{fmt}").unlink()
            with pytest.raises(ModelError, match=f"incomplete.*missing {missing}.{fmt}"):
                read_model(d)


# --- errors of read_model / extract_arrays ----------------------------------------------------


def test_observation_in_image_without_pose_in_memory(make_rec):
    """In memory pycolmap lets an image without pose observe a point: named in the error."""
    rec = make_rec()
    frame = pycolmap.Frame()
    frame.rig_id, frame.frame_id = 1, 42
    image = pycolmap.Image(
        name="unposed.png", keypoints=np.array([[5.0, 6.0]]), camera_id=1, image_id=42
    )
    image.frame_id = 42
    frame.add_data_id(image.data_id)
    rec.add_frame(frame)
    rec.add_image(image)
    rec.add_observation(next(iter(rec.points3D.keys())), pycolmap.TrackElement(42, 0))
    assert not rec.images[42].has_pose
    with pytest.raises(ModelError, match=r"image 42 \(unposed.png\), which has no pose"):
        extract_arrays(Model.from_reconstruction(rec))


def test_read_model_messages(tmp_path, small_rec, write_model):
    with pytest.raises(ModelError, match="does not exist"):
        read_model(tmp_path / "nope")
    d = write_model(small_rec, tmp_path / "m")
    data = (d / "cameras.bin").read_bytes()
    (d / "cameras.bin").write_bytes(data + b"\0" * 5)
    with pytest.raises(ModelError, match="cameras.bin is corrupt"):
        read_model(d)
    (d / "cameras.bin").write_bytes(data[:4])
    with pytest.raises(ModelError, match="cameras.bin is truncated"):
        read_model(d)


def test_apply_points_moves_deletes_and_detaches(small_rec):
    rec = pycolmap.Reconstruction(small_rec)
    _, tracks = extract_arrays(Model.from_reconstruction(rec))
    lengths = tracks.track_lengths
    T = tracks.num_tracks
    keep_point = np.ones(T, bool)
    keep_point[0] = False
    keep_obs = np.ones(len(tracks.obs_xy), bool)
    long_track = int(np.flatnonzero(lengths >= 3)[1])
    first = tracks.offsets[long_track]
    keep_obs[first] = False  # detach one observation of a long track
    xyz = tracks.xyz + 1.0
    apply_points(rec, tracks, xyz, keep_point, keep_obs)
    ids = tracks.point3D_ids
    assert not rec.exists_point3D(int(ids[0]))
    assert rec.num_points3D() == T - 1
    assert rec.points3D[int(ids[long_track])].track.length() == lengths[long_track] - 1
    img, idx = int(tracks.obs_image_ids[first]), int(tracks.obs_point2D_idxs[first])
    assert not rec.images[img].points2D[idx].has_point3D()
    for k in range(1, T):
        np.testing.assert_array_equal(rec.points3D[int(ids[k])].xyz, xyz[k])
    assert rec.compute_num_observations() == small_rec.compute_num_observations() - lengths[0] - 1
    assert small_rec.num_points3D() == T  # the input model is untouched


# --- atomic output folders ----------------------------------------------------------------------


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_atomic_output_dir_leaves_nothing_on_exception(tmp_path, exc):
    out = tmp_path / "out"
    with pytest.raises(exc):
        with atomic_output_dir(out) as tmp:
            assert tmp.parent == tmp_path and tmp.name.startswith(".out.radsfm-tmp-")
            (tmp / "a.bin").write_bytes(b"partial")
            (tmp / "plots").mkdir()
            raise exc("stop")
    assert not out.exists()
    assert _hidden(tmp_path) == []


def test_atomic_output_dir_exception_keeps_existing_output(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output_dir(out, overwrite=True) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("fail")
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]
    assert _hidden(tmp_path) == []


def test_atomic_output_dir_creates_and_replaces(tmp_path):
    out = tmp_path / "sub" / "out"  # the parent is created
    with atomic_output_dir(out) as tmp:
        (tmp / "first.txt").write_text("1")
        assert not out.exists()  # nothing visible before success
    assert sorted(p.name for p in out.iterdir()) == ["first.txt"]

    with atomic_output_dir(out, overwrite=True) as tmp:
        (tmp / "second.txt").write_text("2")
        assert (out / "first.txt").exists()  # the old output stays until success
    assert sorted(p.name for p in out.iterdir()) == ["second.txt"]
    assert _hidden(out.parent) == []


def test_atomic_output_dir_refuses_output_appearing_meanwhile(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ModelError, match="appeared while running"):
        with atomic_output_dir(out) as tmp:
            (tmp / "mine.txt").write_text("x")
            out.mkdir()
            (out / "theirs.txt").write_text("y")
    assert sorted(p.name for p in out.iterdir()) == ["theirs.txt"]
    assert _hidden(tmp_path) == []


# --- check_output -------------------------------------------------------------------------------


def test_check_output(tmp_path, monkeypatch):
    inp = tmp_path / "models" / "input"
    inp.mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    ok = [tmp_path / "out", tmp_path / "models" / "input2", tmp_path / "models" / "inp"]
    for out in ok:
        check_output(inp, out, overwrite=False)
    for same in (
        inp,
        Path(f"{inp}/"),
        Path("models/input"),
        Path("./models/../models/input"),
        inp / ".",
    ):
        with pytest.raises(ModelError, match="must differ from INPUT"):
            check_output(inp, same, overwrite=True)
    link = tmp_path / "link"
    link.symlink_to(inp, target_is_directory=True)
    with pytest.raises(ModelError, match="must differ from INPUT"):
        check_output(inp, link, overwrite=True)
    with pytest.raises(ModelError, match="must differ from INPUT"):
        check_output(link, inp, overwrite=True)

    # OUTPUT inside INPUT, and INPUT inside OUTPUT (also through relative spellings).
    for inside in (inp / "out", inp / "a" / "b", Path("models/input/out")):
        with pytest.raises(ModelError, match="must not be inside the INPUT"):
            check_output(inp, inside, overwrite=True)
    for outer in (tmp_path / "models", tmp_path, Path("models"), Path(".")):
        with pytest.raises(ModelError, match="must not contain the INPUT"):
            check_output(inp, outer, overwrite=True)

    existing = tmp_path / "existing"
    existing.mkdir()
    with pytest.raises(ModelError, match="exists; pass --overwrite"):
        check_output(inp, existing, overwrite=False)
    check_output(inp, existing, overwrite=True)
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(ModelError, match="not a folder"):
        check_output(inp, a_file, overwrite=True)


def test_main_with_real_model_copy(sacre_coeur, tmp_path, tree_hashes):
    """End to end on (a read-only copy of) the real model; the copy is unchanged."""
    from radsfm.config import RetriangulateConfig
    from radsfm.retriangulate import main

    inp = tmp_path / "sfm"
    shutil.copytree(sacre_coeur, inp)
    before = tree_hashes(inp)
    cfg = RetriangulateConfig(plots=False, threads=2)
    try:
        result, report = main(inp, tmp_path / "out", cfg)
    finally:
        inp.chmod(0o755)  # copytree keeps the read-only mode of the shared folder
    assert tree_hashes(inp) == before
    out = pycolmap.Reconstruction(str(tmp_path / "out"))
    assert out.num_points3D() == result.stats["points_out"] > 0.5 * result.stats["tracks_in"]
    assert report["input_format"] == "bin"


def test_atomic_output_dir_replaces_a_symlinked_output(tmp_path):
    """OUTPUT a symlink to a folder: replaced by the new folder, the link's target is untouched and
    no .OUTPUT.radsfm-old-* is left behind."""
    target = tmp_path / "target"
    target.mkdir()
    (target / "keep.txt").write_text("k")
    link = tmp_path / "link"
    link.symlink_to(target, target_is_directory=True)
    with atomic_output_dir(link, overwrite=True) as tmp:
        (tmp / "new.txt").write_text("n")
    assert link.is_dir() and not link.is_symlink()
    assert sorted(p.name for p in link.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in target.iterdir()) == ["keep.txt"]
    assert _hidden(tmp_path) == []


# --- the skeleton read (read_model(points=False)) ------------------------------------------------


def _same_views(a: pycolmap.Reconstruction, b: pycolmap.Reconstruction) -> None:
    assert sorted(a.cameras) == sorted(b.cameras)
    for c, cam in a.cameras.items():
        assert cam.model == b.cameras[c].model and cam.width == b.cameras[c].width
        np.testing.assert_array_equal(cam.params, b.cameras[c].params)
    assert sorted(a.images) == sorted(b.images)
    assert a.num_reg_images() == b.num_reg_images()
    for i, im in a.images.items():
        assert im.name == b.images[i].name and im.camera_id == b.images[i].camera_id
        assert im.has_pose == b.images[i].has_pose
        if im.has_pose:
            np.testing.assert_array_equal(
                im.cam_from_world().matrix(), b.images[i].cam_from_world().matrix()
            )


@pytest.mark.parametrize("variant", ["colmap4", "colmap3", "deregistered"])
def test_skeleton_read_has_the_views_of_the_whole_read(tmp_path, small_rec, write_model, variant):
    rec = pycolmap.Reconstruction(small_rec)
    if variant == "deregistered":
        image_id = sorted(rec.images)[-1]
        for k, p2d in enumerate(rec.images[image_id].points2D):
            if p2d.has_point3D():
                rec.delete_observation(image_id, k)
        rec.deregister_frame(rec.images[image_id].frame_id)
    d = write_model(rec, tmp_path / variant, "bin")
    if variant == "colmap3":
        (d / "rigs.bin").unlink()
        (d / "frames.bin").unlink()
    whole, skel = read_model(d), read_model(d, points=False)
    assert skel._reconstruction is None and skel.skeleton is not None
    if variant == "deregistered":
        assert skel.skeleton.num_reg_images() == small_rec.num_reg_images() - 1
    assert skel.skeleton.num_points3D() == 0
    assert sum(im.num_points2D() for im in skel.skeleton.images.values()) == 0
    assert skel.num_points3D == whole.reconstruction.num_points3D() > 0
    _same_views(skel.cameras_and_poses, whole.reconstruction)
    assert check_model(skel) == check_model(whole.reconstruction)
    (va, ta), (vb, tb) = extract_arrays(skel), extract_arrays(whole)
    for name in ("image_ids", "camera_ids", "model_ids", "params", "image_camera", "R", "t"):
        np.testing.assert_array_equal(getattr(va, name), getattr(vb, name))
    np.testing.assert_array_equal(ta.obs_xy, tb.obs_xy)
    np.testing.assert_array_equal(ta.offsets, tb.offsets)
    assert skel._reconstruction is None  # nothing above needed the whole model
    full = skel.reconstruction  # read on first use
    assert full.num_points3D() == whole.reconstruction.num_points3D()
    _same_views(full, whole.reconstruction)


def test_skeleton_read_of_a_real_model_and_of_text(sacre_coeur, tmp_path):
    skel, whole = read_model(sacre_coeur, points=False), read_model(sacre_coeur)
    _same_views(skel.cameras_and_poses, whole.reconstruction)
    txt = tmp_path / "txt"
    txt.mkdir()
    whole.reconstruction.write_text(str(txt))
    t = read_model(txt, points=False)  # text is read whole either way
    assert t._reconstruction is not None and t.skeleton is None


def test_retriangulate_reads_no_points_with_pycolmap(small_model_dir, tmp_path, monkeypatch):
    from radsfm.io import colmap
    from radsfm.retriangulate import main

    inp = small_model_dir()
    read = []
    real = colmap._read_pycolmap
    monkeypatch.setattr(
        colmap, "_read_pycolmap", lambda p, *a, **k: read.append(p) or real(p, *a, **k)
    )
    main(inp, tmp_path / "out")
    assert len(read) == 1 and read[0] != inp  # the skeleton's temporary folder only
    back = pycolmap.Reconstruction(str(tmp_path / "out"))
    assert back.num_points3D() > 0 and back.num_reg_images() == 5


@pytest.mark.parametrize("big", [False, True])
def test_image_rows_matches_a_dict_lookup(big):
    """io.validate.image_rows (an id table, or a binary search for large ids) against a dict."""
    from radsfm.io.validate import MAX_ID_TABLE, image_rows

    rng = np.random.default_rng(int(big))
    ids = rng.choice(np.arange(1, 500), 40, replace=False) + (MAX_ID_TABLE if big else 0)
    obs = np.concatenate([rng.choice(ids, 1000), [ids.max() + 1, 0]])  # two unknown ids
    rng.shuffle(obs)
    row, known = image_rows(ids, obs)
    where = {int(i): k for k, i in enumerate(ids)}
    assert known.tolist() == [int(o) in where for o in obs]
    assert all(row[k] == where[int(o)] for k, o in enumerate(obs) if known[k])
    assert image_rows(ids, obs[:0])[0].size == 0
