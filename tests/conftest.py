"""Shared fixtures: the real COLMAP models in ../shared/data and small synthetic models on disk."""

from __future__ import annotations

import hashlib
import zlib  # noqa: F401  (before pycolmap: see radsfm/__init__.py)
from pathlib import Path

import pycolmap
import pytest

from radsfm.synthetic import SyntheticOptions, make_synthetic_model

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
SACRE_COEUR = SHARED_DATA / "hloc-sacre-coeur" / "colmap_sfm"

SMALL = SyntheticOptions(num_points=300, num_images=5, seed=3)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def sacre_coeur(shared_data: Path) -> Path:
    """The real hloc sacre-coeur COLMAP model (read only: copy it before changing anything)."""
    if not (SACRE_COEUR / "points3D.bin").is_file():
        pytest.skip(f"real COLMAP model not found at {SACRE_COEUR}")
    return SACRE_COEUR


def _small_reconstruction(**kw) -> pycolmap.Reconstruction:
    """A fresh small seeded synthetic model (300 points, 5 images unless overridden)."""
    opts = SyntheticOptions(**{**SMALL.__dict__, **kw})
    return make_synthetic_model(opts).reconstruction


def _write_model(rec: pycolmap.Reconstruction, path: Path, fmt: str = "bin") -> Path:
    path.mkdir(parents=True, exist_ok=True)
    if fmt == "bin":
        rec.write_binary(str(path))
    else:
        rec.write_text(str(path))
    return path


def _tree_hashes(root: Path) -> dict[str, str]:
    """relative path -> sha256 of every file below ``root`` (and '<dir>' for folders)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = "<dir>" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="session")
def small_rec() -> pycolmap.Reconstruction:
    """Shared small synthetic model: do not modify (copy with pycolmap.Reconstruction(rec))."""
    return _small_reconstruction()


@pytest.fixture
def small_model_dir(tmp_path: Path, small_rec: pycolmap.Reconstruction):
    """Writer of the small synthetic model: ``small_model_dir(fmt='bin', name='input')``."""

    def make(fmt: str = "bin", name: str = "input") -> Path:
        return _write_model(small_rec, tmp_path / name, fmt)

    return make


@pytest.fixture(scope="session")
def make_rec():
    """Factory of fresh small synthetic models: ``make_rec(camera_model=..., seed=...)``."""
    return _small_reconstruction


@pytest.fixture(scope="session")
def write_model():
    """``write_model(rec, folder, fmt='bin'|'txt') -> folder`` with pycolmap's writers."""
    return _write_model


@pytest.fixture(scope="session")
def tree_hashes():
    """``tree_hashes(folder) -> {relative path: sha256}`` of every file below the folder."""
    return _tree_hashes


@pytest.fixture(scope="module")
def cluster():
    """A real Dask LocalCluster of 2 worker processes (threads_per_worker=1), started once per test
    module; yields its scheduler address. Skips without ``distributed``."""
    import logging

    distributed = pytest.importorskip("distributed")
    c = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    )
    try:
        yield c.scheduler_address
    finally:
        c.close()
