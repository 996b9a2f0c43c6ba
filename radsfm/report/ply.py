"""Binary PLY point clouds (x, y, z float32, red/green/blue uint8), openable by COLMAP's viewers,
MeshLab, CloudCompare and open3d. Written with numpy in one block, no per-point Python."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def error_colors(errors: np.ndarray, max_error: float) -> np.ndarray:
    """Blue (0 px) -> green -> yellow -> red (>= max_error px); grey where not finite."""
    e = np.asarray(errors, dtype=float)
    s = np.clip(np.nan_to_num(e, nan=0.0) / max(max_error, 1e-12), 0.0, 1.0)
    stops = np.array([[0, 0, 255], [0, 200, 0], [255, 220, 0], [255, 0, 0]], dtype=float)
    x = s * (len(stops) - 1)
    i = np.minimum(x.astype(int), len(stops) - 2)
    f = (x - i)[:, None]
    rgb = stops[i] * (1 - f) + stops[i + 1] * f
    rgb[~np.isfinite(e)] = 128
    return rgb.astype(np.uint8)


def write_ply(path: Path, xyz: np.ndarray, rgb: np.ndarray) -> None:
    xyz = np.asarray(xyz, dtype=np.float32)
    rgb = np.asarray(rgb, dtype=np.uint8)
    n = len(xyz)
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {n}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    rec = np.empty(
        n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")]
    )
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rec["r"], rec["g"], rec["b"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(rec.tobytes())


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Reads back what write_ply writes (for tests)."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii")
    n = int(
        next(line.split()[2] for line in header.splitlines() if line.startswith("element vertex"))
    )
    rec = np.frombuffer(
        data[end:],
        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")],
        count=n,
    )
    xyz = np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(float)
    rgb = np.column_stack([rec["r"], rec["g"], rec["b"]])
    return xyz, rgb
