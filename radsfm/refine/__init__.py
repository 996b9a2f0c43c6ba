"""``radsfm refine``: the three steps in rounds, with bundle adjustment (``refine.pipeline``)."""

from radsfm.refine.pipeline import RefineResult, refine

__all__ = ["RefineResult", "refine"]
