"""The input's tracks given back to a refined model before it is re-triangulated.

A step with a poor camera (the first adjustment from a wrong focal, a re-triangulation with a
model still too weak) detaches the observations it cannot explain, typically those far from the
principal point, and deletes points it cannot triangulate. Once detached, no later step would
see them again: re-triangulation works on the tracks it is given, and the bundle adjustment only
filters. So before each re-triangulation refine re-attaches every observation of the source
model (the input, or the known-rotation start) that the current model lacks, and the points it
deleted, and lets the track triangulator's LO-RANSAC decide again with the current cameras and
poses, as COLMAP's track completion does after its adjustments. ``restore_tracks`` is one Python
step per missing observation, never per kept one.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pycolmap

from radsfm.io.colmap import TrackArrays


def restore_tracks(rec: pycolmap.Reconstruction, source: TrackArrays, keys: np.ndarray) -> int:
    """Re-attaches to ``rec`` the observations of ``source`` (``extract_arrays`` tracks of the
    model ``rec`` was made from, so that point ids agree) that it lacks; ``keys``: the keys
    (image id << 32 | point2D index) of ``rec``'s observations (``_observations``). A point of
    ``source`` that ``rec`` deleted comes back with its id and the source's position when at
    least 2 of its observations can be attached. An observation is skipped when its image has no
    pose in ``rec`` or its 2D point already observes another point. Returns the observations
    attached."""
    src_keys = (source.obs_image_ids.astype(np.int64) << 32) | source.obs_point2D_idxs
    missing = np.flatnonzero(~np.isin(src_keys, keys))
    if not len(missing):
        return 0
    owner = np.repeat(np.arange(source.num_tracks), source.track_lengths)
    images, points = rec.images, rec.points3D
    free: dict[int, list[pycolmap.TrackElement]] = defaultdict(list)
    for o in missing:
        img, p2d = int(source.obs_image_ids[o]), int(source.obs_point2D_idxs[o])
        if img not in images or not images[img].has_pose:
            continue
        p = images[img].points2D[p2d]
        if p.has_point3D():
            continue
        free[int(owner[o])].append(pycolmap.TrackElement(img, p2d))
    attached = 0
    for k, elements in free.items():
        pid = int(source.point3D_ids[k])
        if pid in points:
            for el in elements:
                rec.add_observation(pid, el)
            attached += len(elements)
        elif len(elements) >= 2:
            point = pycolmap.Point3D()
            point.xyz = source.xyz[k]
            point.track = pycolmap.Track(elements)
            rec.add_point3D_with_id(pid, point)
            attached += len(elements)
    return attached
