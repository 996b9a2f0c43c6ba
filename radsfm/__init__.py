"""radsfm: refinement of COLMAP sparse models taken with wide-angle, fisheye and phone cameras."""

__version__ = "0.1.0"
