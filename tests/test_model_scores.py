"""The auto score's two parts (radsfm.rational), shared by every model choice: the noise estimate
and the truncated, penalised score."""

from __future__ import annotations

import math

import numpy as np

from radsfm.rational import MIN_SIGMA_PX, noise_sigma, truncated_score


def test_noise_sigma_recovers_the_sigma_of_gaussian_image_noise():
    rng = np.random.default_rng(0)
    e = np.linalg.norm(rng.normal(0.0, 0.7, (20000, 2)), axis=1)
    e[:500] = 50.0  # outliers above max_error do not move the estimate
    assert abs(noise_sigma([e], 4.0) - 0.7) < 0.02
    # several candidates: the best one's estimate; one without inliers does not count
    worse = 2.0 * e
    none = np.full(10, 9.0)
    assert noise_sigma([worse, e, none], 4.0) == noise_sigma([e], 4.0)
    assert noise_sigma([none], 4.0) == 1.0
    assert noise_sigma([np.zeros(5)], 4.0) == MIN_SIGMA_PX  # noise-free data: the floor


def test_truncated_score_by_hand():
    e = np.array([0.5, 1.0, 10.0, np.inf, np.nan])
    T, sigma = 2.0, 0.5
    fit = (0.25 + 1.0 + 4.0 + 4.0 + 4.0) / sigma**2
    assert math.isclose(truncated_score(e, T, 3, sigma), fit + 3 * math.log(5))
    assert math.isclose(truncated_score(e, T, 3, sigma, penalty=2.0), fit + 6 * math.log(5))
