"""The rational radial models of paper 001: catalogue, names, projection and the auto score.

Paper 001 (Larsson et al., ICCV 2019) writes the lens as a radial rational function, eq. (4),

    h(r) = (1 + sum_k mu_k r^2k) / (1 + sum_k lambda_k r^2k),

used as a distortion model D(np, nd) (x = f h(|p|) p, p the pinhole point) or an undistortion
model U(np, nd) (p = h(|x| / f) x / f). The catalogue of the models the core implements (code
'D20', paper name 'D(2,0)', kind, parameter counts, minimal sample of the upgrade) is the C++
table of ``_core.rational_models()``; everything here, the config and the CLI read it from there.

``auto_scores`` is the one model-selection score of radsfm (``distortion: auto`` in localize and
in the known-rotation upgrade): truncated squared residuals over a shared noise estimate plus a
BIC-like penalty per distortion parameter.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from radsfm import _core
from radsfm.errors import ConfigError


@dataclass(frozen=True)
class RationalModel:
    code: str  # core spelling, 'D20'
    name: str  # paper spelling, 'D(2,0)'
    kind: str  # 'D' (distortion) or 'U' (undistortion)
    num_mu: int  # np: numerator coefficients
    num_lambda: int  # nd: denominator coefficients
    minimal_sample: int  # points of the minimal upgrade (2 + np + nd)

    @property
    def num_params(self) -> int:
        return self.num_mu + self.num_lambda


def _catalogue() -> dict[str, RationalModel]:
    return {
        m.code: RationalModel(m.code, m.name, m.kind, m.num_mu, m.num_lambda, m.minimal_sample)
        for m in _core.rational_models()
    }


MODELS: dict[str, RationalModel] = _catalogue()
IMPLEMENTED: tuple[str, ...] = tuple(MODELS)
# The models ``distortion: auto`` tries by default (localize and known-rotation), and the weight of
# the auto score's penalty per distortion parameter (1 = BIC).
AUTO_CANDIDATES: tuple[str, ...] = ("D10", "D20", "D30", "U01", "U10", "U02", "U03")
AUTO_PENALTY = 2.0
# Rayleigh median: the median of |e| for isotropic 2D Gaussian noise of per-axis std sigma.
RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))  # median of a 2D Gaussian error norm / sigma
MIN_SIGMA_PX = 0.05  # floor of the noise estimate of the auto score (noise-free data)


def paper_name(code: str) -> str:
    """'D20' -> 'D(2,0)'."""
    return MODELS[code].name


def parse_distortion(value: Any, key: str = "localize.distortion") -> str:
    """'auto', or a model in paper ('D(2,0)') or core ('D20') spelling -> 'auto' / 'D20'.

    Raises ConfigError naming ``key`` for unknown names."""
    choices = "auto, " + ", ".join(paper_name(c) for c in IMPLEMENTED)
    if not isinstance(value, str):
        raise ConfigError(f"{key} must be one of {choices}, got {value!r}")
    s = re.sub(r"[\s(),]", "", value).upper()
    if s == "AUTO":
        return "auto"
    if s not in MODELS:
        raise ConfigError(f"{key} must be one of {choices}, got {value!r}")
    return s


def model_codes(code: str, candidates, key: str) -> list[str]:
    """The models to solve for a requested ``code`` (from ``parse_distortion``): the candidates
    (``key`` names them in errors), each once in order, for 'auto'; else the one model."""
    if code != "auto":
        return [code]
    return list(dict.fromkeys(parse_distortion(c, key) for c in candidates))


def project(
    X_cam_or_world: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    f: float,
    mu,
    lam,
    code: str,
    pp: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) of points through the rational model (the core's project_radial) and a
    validity mask (NaN rows: behind the camera or past the model's fold)."""
    X = np.ascontiguousarray(X_cam_or_world, dtype=np.float64).reshape(-1, 3)
    uv, valid = _core.project_radial(
        X,
        np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(t, dtype=np.float64),
        float(f),
        [float(v) for v in mu],
        [float(v) for v in lam],
        code,
        np.ascontiguousarray(pp, dtype=np.float64),
    )
    uv = np.array(uv, dtype=np.float64).reshape(-1, 2)
    valid = np.asarray(valid, dtype=bool).reshape(-1) & np.all(np.isfinite(uv), axis=1)
    uv[~valid] = np.nan
    return uv, valid


def noise_sigma(errors: Sequence[np.ndarray], max_error: float) -> float:
    """One noise estimate (px) for candidate fits of the same matches: the lowest of their median
    inlier errors (<= ``max_error``) over the Rayleigh median (the median of a 2D Gaussian error
    norm is sigma sqrt(2 ln 2)), floored at MIN_SIGMA_PX; 1 when no fit has an inlier."""
    medians = [float(np.median(e[e <= max_error])) for e in errors if np.any(e <= max_error)]
    return max(min(medians) / RAYLEIGH_MEDIAN, MIN_SIGMA_PX) if medians else 1.0


def truncated_score(
    errors: np.ndarray, max_error: float, num_params: int, sigma: float, penalty: float = 1.0
) -> float:
    """sum_i min(e_i^2, max_error^2) / sigma^2 + penalty * num_params * ln(n) (non-finite
    errors count as max_error): the auto score's formula, shared by every model choice."""
    e = np.where(np.isfinite(errors), errors, np.inf)
    fit = float(np.sum(np.minimum(e**2, max_error**2))) / sigma**2
    return fit + penalty * num_params * math.log(max(len(e), 2))


def auto_scores(
    errors: dict[str, np.ndarray], max_error: float, penalty: float = AUTO_PENALTY
) -> dict[str, dict[str, Any]]:
    """The auto score of each candidate model (lower is better) from its reprojection errors
    (px, inf where a match does not project) on the same matches (``truncated_score``):

        score = sum_i min(e_i^2, max_error^2) / sigma^2 + penalty * k * ln(n),

    k the model's distortion parameters, n the matches, sigma one noise estimate shared by the
    candidates (``noise_sigma``) so that the fits are compared on one scale; truncation makes the
    score robust to the outliers any candidate leaves."""
    clean = {code: np.where(np.isfinite(e), e, np.inf) for code, e in errors.items()}
    sigma = noise_sigma(list(clean.values()), max_error)
    scores: dict[str, dict[str, Any]] = {}
    for code, e in clean.items():
        k = MODELS[code].num_params
        scores[code] = {
            "score": truncated_score(e, max_error, k, sigma, penalty),
            "inliers": int(np.sum(e <= max_error)),
            "num_params": k,
            "sigma_px": sigma,
        }
    return scores
