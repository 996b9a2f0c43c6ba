"""radsfm: refinement of COLMAP sparse models taken with wide-angle, fisheye and phone cameras."""

from importlib.metadata import PackageNotFoundError, version

try:  # the version is written once, in pyproject.toml
    __version__ = version("radsfm")
except PackageNotFoundError:  # pragma: no cover - a source tree without an install
    __version__ = "0+unknown"
