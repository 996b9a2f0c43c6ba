"""refine.tracks.restore_tracks: what earlier steps detached comes back, exactly."""

from __future__ import annotations

import numpy as np
import pycolmap

from radsfm.io.colmap import Model, extract_arrays
from radsfm.refine.bundle import observation_keys
from radsfm.refine.tracks import restore_tracks
from radsfm.synthetic.room import RoomOptions, make_room_scene


def _tracks(rec: pycolmap.Reconstruction) -> dict[int, set[tuple[int, int]]]:
    return {
        int(pid): {(int(e.image_id), int(e.point2D_idx)) for e in p.track.elements}
        for pid, p in rec.points3D.items()
    }


def test_detached_observations_and_deleted_points_are_restored_exactly():
    src = make_room_scene(RoomOptions(num_images=6, num_points=300, seed=3)).reconstruction
    source = extract_arrays(Model.from_reconstruction(src))[1]
    rec = pycolmap.Reconstruction(src)
    rng = np.random.default_rng(0)
    pids = sorted(rec.points3D.keys())
    deleted = [int(p) for p in rng.choice(pids, 10, replace=False)]
    for p in deleted:
        rec.delete_point3D(p)
    detached = 0
    for p in [q for q in pids if q not in deleted][:40]:
        el = rec.points3D[p].track.elements[0]
        rec.delete_observation(int(el.image_id), int(el.point2D_idx))
        detached += 1
    n_deleted_obs = sum(src.points3D[p].track.length() for p in deleted)
    moved = {p: rec.points3D[p].xyz.copy() for p in pids[-3:] if p in rec.points3D}
    for p in moved:  # a position the current model changed is kept (not the source's)
        rec.points3D[p].xyz = moved[p] + 0.5
    got = restore_tracks(rec, source, observation_keys(rec))
    assert got == detached + n_deleted_obs
    assert _tracks(rec) == _tracks(src)
    for p in deleted:
        np.testing.assert_array_equal(rec.points3D[p].xyz, src.points3D[p].xyz)
    for p in moved:
        np.testing.assert_array_equal(rec.points3D[p].xyz, moved[p] + 0.5)
    assert rec.compute_num_observations() == src.compute_num_observations()
    assert restore_tracks(rec, source, observation_keys(rec)) == 0  # nothing left to restore


def test_observations_that_cannot_be_attached_are_skipped():
    src = make_room_scene(RoomOptions(num_images=6, num_points=300, seed=4)).reconstruction
    source = extract_arrays(Model.from_reconstruction(src))[1]
    rec = pycolmap.Reconstruction(src)
    # image 2 loses its pose: its observations cannot come back
    rec.deregister_frame(rec.images[2].frame_id)
    assert not rec.images[2].has_pose
    # q re-uses a 2D point of p: p's observation there stays detached
    p, q = sorted(rec.points3D.keys())[:2]
    el = next(e for e in rec.points3D[p].track.elements if e.image_id != 2)
    img, p2d = int(el.image_id), int(el.point2D_idx)
    rec.delete_observation(img, p2d)
    rec.add_observation(q, pycolmap.TrackElement(img, p2d))
    # a point observed in image 2 and two others, deleted, one of its 2D points re-used by q:
    # only one observation could be attached, so it stays deleted
    lone = next(
        int(pid)
        for pid, pt in rec.points3D.items()
        if pid not in (p, q)
        and pt.track.length() == 2
        and not {e.image_id for e in pt.track.elements}
        & {img, rec.points3D[q].track.elements[0].image_id}
        and any(e.image_id == 2 for e in src.points3D[pid].track.elements)
    )
    e1 = rec.points3D[lone].track.elements[0]
    i1, k1 = int(e1.image_id), int(e1.point2D_idx)
    rec.delete_point3D(lone)
    rec.add_observation(q, pycolmap.TrackElement(i1, k1))
    before = rec.compute_num_observations()
    got = restore_tracks(rec, source, observation_keys(rec))
    assert got == 0
    assert rec.compute_num_observations() == before
    assert rec.images[img].points2D[p2d].point3D_id == q
    assert rec.images[i1].points2D[k1].point3D_id == q
    assert lone not in rec.points3D
