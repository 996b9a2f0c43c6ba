"""Reference implementations (COLMAP's own way) that radsfm is compared against."""

from radsfm.baselines.colmap_triangulation import colmap_retriangulate

__all__ = ["colmap_retriangulate"]
