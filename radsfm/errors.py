"""Every error type of radsfm, in one module with no dependencies.

The CLI turns each of them into a one-line message and a non-zero exit (``radsfm.cli``); the
library raises them with a message that names the file, option, image or point at fault.

* ``ConfigError``: an invalid configuration file, key or value.
* ``EngineError``: the execution engine cannot be used (a ``ConfigError``).
* ``ModelError``: the input is not a usable COLMAP model.
* ``UnsupportedCameraModelError`` / ``InvalidCameraError``: a camera radsfm cannot use.
* ``KnownRotationError``: the known-rotation problem cannot be solved.
"""

from __future__ import annotations


class ConfigError(ValueError):
    """An invalid configuration file, key or value (the message names it)."""


class EngineError(ConfigError):
    """The engine cannot be used (unknown name, Dask missing, scheduler unreachable)."""


class ModelError(ValueError):
    """The input is not a usable COLMAP model (the message names the problem)."""


class UnsupportedCameraModelError(ValueError):
    """The camera's model is not implemented (e.g. EUCM, EQUIRECTANGULAR)."""


class InvalidCameraError(ValueError):
    """The camera's parameters or image size are unusable."""


class KnownRotationError(RuntimeError):
    """The problem cannot be solved (HiGHS failure or time limit, infeasible cheirality, ...)."""
