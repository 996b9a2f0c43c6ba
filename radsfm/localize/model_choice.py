"""Which COLMAP model represents a shared camera, when several were fitted (``localize.shared``).

Without an exact conversion of the voted rational model (and no ``camera_model`` given), each
refit target (OPENCV_FISHEYE, FULL_OPENCV, ...) is fitted jointly over the camera's images
(``shared_fit.fit_shared``) and one is written. Two criteria:

* ``auto_scores``, in-sample: sum over every match of every image of min(e^2, T^2) / sigma^2
  (an image a fit could not pose counts all its matches at T) + auto_penalty * (refined
  intrinsics) * ln(matches), a BIC-like score;
* ``held_out_scores``, out-of-sample, used when the fits share at least ``CV_MIN_IMAGES`` posed
  images: K-fold cross-validation over images. For each fold the camera is refitted on the
  other images (their poses and inliers from the full fit, ``refine_shared``), each held-out
  image is posed with that camera fixed (from its full-fit pose), and all its matches are scored
  by min(e^2, T^2) (the principal point stays at the full fit's). Folds interleave the image
  ids (``ids[k::K]``), so every fold spans the sequence and nothing is random. The choice
  follows the one-standard-error rule (``choose_by_held_out``): the simplest model within one
  standard error of the lowest held-out error.

Why the held-out error decides: a richer model can fit the images it was fitted on better while
imaging the rest of the field worse. Measured on a real fisheye chessboard (24 views,
``ros-fisheye-chessboard``): FULL_OPENCV won the in-sample score by 3 units (4,516 against
OPENCV_FISHEYE's 4,519); left out, the one view at the field's border was predicted at 14.9 px^2
against 2.2 (leave-one-out; 5-fold: 302.2 against 297.6 px^2 in total). OpenCV's own fisheye
calibration of those corners agrees with the OPENCV_FISHEYE fit to 0.15 px over the coverage,
and with FULL_OPENCV's to 1.7 px. A calibration is for imaging rays the fit did not see, which
is what the held-out error measures; the in-sample score only counts parameters. Where the
richer model is better on held-out views consistently (Tears of Steel problem_02, 440 views:
FULL_OPENCV lower by 4.4 px^2 against a standard error of 1.3), it is chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from radsfm.cameras import fold_in_field
from radsfm.config import LocalizeConfig
from radsfm.localize.joint_refinement import View, refine_shared, refined_param_indices
from radsfm.localize.shared_fit import SharedFit, reprojection_errors
from radsfm.rational import noise_sigma, truncated_score

CV_FOLDS = 5  # folds over images (fewer images: one image per fold)
CV_MIN_IMAGES = 4  # fewer common posed images than this: the in-sample score decides
CV_ITERATIONS = 10  # LM iterations of a fold's refit and of a held-out pose (both start close)
CV_TOLERANCE = 1e-7  # ... ending on a relative cost decrease below this (the errors compared
# differ by ~1e-4 of the total between models; 1e-7 of it is far below that)


def folds_in_field(fit: SharedFit, usable) -> str | None:
    """Why the fit's camera cannot represent the lens where its inliers are
    (``cameras.fold_in_field``: its image radius stops growing inside the field they reach, so
    two ray directions meet at one pixel), or None. A refit can put a rational model's pole just
    beyond the rays it was fitted on."""
    Xc = [
        im.X[fit.inliers[im.image_id]] @ np.asarray(fit.poses[im.image_id][0]).T
        + fit.poses[im.image_id][1]
        for im in usable
        if im.image_id in fit.poses
    ]
    return fold_in_field(fit.camera, np.vstack(Xc)) if Xc else None


def _fit_errors(fit: SharedFit, im: Any) -> np.ndarray:
    """All matches of image ``im`` under the full fit (inf: the fit did not pose it)."""
    if im.image_id not in fit.poses:
        return np.full(len(im.x), np.inf)
    return reprojection_errors(fit.camera, *fit.poses[im.image_id], im.x, im.X)


def auto_scores(fits: dict[str, SharedFit], usable, cfg: LocalizeConfig) -> dict[str, float]:
    """The in-sample score of each joint fit (module docstring), sigma from the best fit's median
    inlier error."""
    T = float(cfg.max_error)
    errs = {m: np.concatenate([_fit_errors(fit, im) for im in usable]) for m, fit in fits.items()}
    sigma = noise_sigma(list(errs.values()), T)
    return {
        m: truncated_score(
            e,
            T,
            len(refined_param_indices(fits[m].camera, cfg.refine_principal_point)),
            sigma,
            float(cfg.auto_penalty),
        )
        for m, e in errs.items()
    }


def _view(fit: SharedFit, im: Any) -> View:
    R, t = fit.poses[im.image_id]
    inl = fit.inliers[im.image_id]
    return View(R, t, im.x[inl], im.X[inl])


def held_out_error(
    fit: SharedFit, usable, held: list[int], cfg: LocalizeConfig
) -> dict[int, float]:
    """Per ``held`` image (all posed by the fit), the sum of min(e^2, T^2) over its matches,
    posed with the camera refitted without the held images (module docstring); px^2."""
    T2 = float(cfg.max_error) ** 2
    loss = 0.5 * float(cfg.max_error)
    held_set = set(held)
    train = [
        _view(fit, im) for im in usable if im.image_id in fit.poses and im.image_id not in held_set
    ]
    if not train:
        return {i: math.inf for i in held}
    # the principal point stays at the full fit's: the folds compare the models' distortion
    # and focal length, and a refitted point would cost each fold its Wald test and redo
    ref = refine_shared(fit.camera, train, loss_scale=loss, max_iterations=CV_ITERATIONS,
                        tolerance=CV_TOLERANCE, covariance=False)  # fmt: skip
    # the held-out poses with that camera fixed: one call, as the views are independent (no
    # shared parameter: the problem separates, and its optimum is each view's own)
    held_ims = [im for im in usable if im.image_id in held_set]
    posed = refine_shared(
        ref.camera, [_view(fit, im) for im in held_ims], loss_scale=loss,
        refine_intrinsics=False, max_iterations=CV_ITERATIONS, tolerance=CV_TOLERANCE,
    )  # fmt: skip
    out: dict[int, float] = {}
    for im, v in zip(held_ims, posed.views, strict=True):
        e = reprojection_errors(ref.camera, v.R, v.t, im.x, im.X)
        out[im.image_id] = float(np.sum(np.minimum(e * e, T2)))
    return out


@dataclass
class HeldOut:
    """The cross-validation of the fits: per model, its total (px^2: the held-out errors of the
    images every fit posed + its in-sample truncated errors on the rest) and the held-out error
    of each common image."""

    totals: dict[str, float]
    per_image: dict[str, dict[int, float]]


def held_out_scores(fits: dict[str, SharedFit], usable, cfg: LocalizeConfig) -> HeldOut | None:
    """The K-fold cross-validation of the module docstring; None below ``CV_MIN_IMAGES``
    images posed by every fit."""
    common = sorted(set.intersection(*(set(f.poses) for f in fits.values())))
    if len(common) < CV_MIN_IMAGES:
        return None
    k = min(CV_FOLDS, len(common))
    folds = [common[j::k] for j in range(k)]
    T2 = float(cfg.max_error) ** 2
    common_set = set(common)
    out = HeldOut({}, {})
    for m, fit in fits.items():
        rest = sum(
            float(np.sum(np.minimum(_fit_errors(fit, im) ** 2, T2)))
            for im in usable
            if im.image_id not in common_set
        )
        per: dict[int, float] = {}
        for f in folds:
            per.update(held_out_error(fit, usable, f, cfg))
        out.per_image[m] = per
        out.totals[m] = rest + float(sum(per.values()))
    return out


def choose_by_held_out(fits: dict[str, SharedFit], cv: HeldOut) -> tuple[str, dict[str, Any]]:
    """The one-standard-error rule (Hastie, Tibshirani & Friedman, The Elements of Statistical
    Learning, Sec. 7.10): the model with the fewest refined parameters whose cross-validated
    total exceeds the lowest by no more than the standard error of their difference,
    sqrt(n) std(d_i) over the n common images' paired differences d_i. A difference within it
    is not evidence for the richer model, whose extra parameters then only extrapolate worse.
    (The chosen model, the record of the rule.)"""
    best = min(cv.totals, key=lambda m: cv.totals[m])
    ids = sorted(cv.per_image[best])
    record: dict[str, Any] = {"lowest": best, "standard_errors_px2": {}}
    order = sorted(fits, key=lambda m: (len(refined_param_indices(fits[m].camera)), m))
    for m in order:
        if m == best:
            return m, record
        d = np.array([cv.per_image[m][i] - cv.per_image[best][i] for i in ids])
        se = float(np.sqrt(len(d)) * np.std(d, ddof=1)) if len(d) > 1 else 0.0
        record["standard_errors_px2"][m] = se
        if np.all(np.isfinite(d)) and cv.totals[m] - cv.totals[best] <= se:
            return m, record
    return best, record
