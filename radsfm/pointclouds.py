"""Point-cloud registration through open3d (imported lazily).

``similarity_registration`` is the robust alignment of the papers' 3D-RMS figures (paper 002,
Table 1): open3d's correspondence-based RANSAC registration with scaling, the correspondences
being the same point's estimate and reference, the inlier threshold 0.1 x the reference cloud's
standard deviation; the 3D-RMS is then reported over all points and over the RANSAC inliers.

The Linux x86_64 wheel we depend on (``open3d-cpu``) links ``libusb-1.0.so.0``, which minimal
systems lack; ``libusb-package`` ships it as a wheel and it is preloaded before the import, so no
system package is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["import_open3d", "similarity_registration", "RegistrationResult"]


def import_open3d():
    """The open3d module (preloading libusb from libusb-package where needed)."""
    try:
        import open3d

        return open3d
    except ImportError as e:
        if "libusb" not in str(e):
            raise ImportError(f"open3d is not usable: {e} (pip install open3d)") from None
    import ctypes

    try:
        import libusb_package
    except ImportError:
        raise ImportError(
            "open3d needs libusb-1.0: pip install libusb-package (or the system libusb)"
        ) from None
    ctypes.CDLL(str(libusb_package.get_library_path()), mode=ctypes.RTLD_GLOBAL)
    import open3d

    return open3d


@dataclass
class RegistrationResult:
    transformation: np.ndarray  # (4, 4): est -> reference (scale in the rotation block)
    rms_all: float  # in the reference's units
    rms_inliers: float
    num_inliers: int
    threshold: float


def similarity_registration(
    est: np.ndarray, ref: np.ndarray, threshold_factor: float = 0.1, seed: int = 0
) -> RegistrationResult:
    """Robust similarity est -> ref with known correspondences (row i of each), open3d RANSAC."""
    o3d = import_open3d()
    reg = o3d.pipelines.registration
    est = np.ascontiguousarray(est, float)
    ref = np.ascontiguousarray(ref, float)
    if len(est) != len(ref) or len(est) < 3:
        raise ValueError("similarity_registration needs >= 3 corresponding points")
    o3d.utility.random.seed(int(seed))
    thr = float(threshold_factor * np.mean(np.std(ref, axis=0)))
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(est))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(ref))
    corr = o3d.utility.Vector2iVector(np.repeat(np.arange(len(est), dtype=np.int32)[:, None], 2, 1))
    res = reg.registration_ransac_based_on_correspondence(
        src,
        dst,
        corr,
        thr,
        reg.TransformationEstimationPointToPoint(with_scaling=True),
        3,
        [],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    T = np.asarray(res.transformation)
    mapped = est @ T[:3, :3].T + T[:3, 3]
    d = np.linalg.norm(mapped - ref, axis=1)
    inl = d < thr
    return RegistrationResult(
        T,
        float(np.sqrt(np.mean(d**2))),
        float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else float("nan"),
        int(inl.sum()),
        thr,
    )
