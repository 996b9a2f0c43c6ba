"""``radsfm localize``: pose, focal length and distortion of images from their 2D-3D matches
(paper 001: 1D radial P5P + rational-model upgrade inside LO-RANSAC, then refinement).

* ``pipeline``: ``localize(model, config)``, the library entry point, and the per-image work;
* ``camera_fit``: the COLMAP camera of an estimated rational model (exact or refitted);
* ``degeneracy``: paper 001 Sec. 4.3's degenerate configurations, flagged per image;
* ``outputs``: folder in, folder out (``main``), the plots and the report.
"""

from radsfm.localize.outputs import main, plotted_images, write_outputs
from radsfm.localize.pipeline import (
    ImageLocalization,
    LocalizationResult,
    localize,
    localize_image,
    localize_task,
    select_images,
)

__all__ = [
    "ImageLocalization",
    "LocalizationResult",
    "localize",
    "localize_image",
    "localize_task",
    "main",
    "plotted_images",
    "select_images",
    "write_outputs",
]
