"""Closed-form real roots of quartics (used by ITD's quartic lambda solver) against numpy.roots."""

import numpy as np
import pytest

from radsfm import _core


def _real_roots(c):
    r = np.roots(c)
    return np.sort(r[np.abs(r.imag) < 1e-7 * np.maximum(1, np.abs(r))].real)


@pytest.mark.parametrize("seed", range(5))
def test_quartic_random_real_roots(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        roots = np.sort(rng.normal(scale=rng.uniform(0.1, 10), size=4))
        lead = rng.uniform(0.5, 2) * rng.choice([-1, 1])
        c = lead * np.poly(roots)
        got = np.sort(_core.solve_quartic_real(*c))
        assert len(got) == 4
        np.testing.assert_allclose(got, roots, rtol=1e-6, atol=1e-8 * np.abs(roots).max())


def test_quartic_complex_pairs_and_mixed():
    rng = np.random.default_rng(7)
    for _ in range(300):
        c = rng.normal(size=5)
        want = _real_roots(c)
        got = np.sort(_core.solve_quartic_real(*c))
        # Every returned value is a root, and every real root is found (up to near-double roots).
        for x in got:
            assert abs(np.polyval(c, x)) <= 1e-8 * np.polyval(np.abs(c), abs(x))
        if len(want) and np.min(np.diff(want), initial=1) > 1e-3:
            assert len(got) == len(want)
            np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-9)


def test_quartic_degenerates_to_lower_degree():
    # Leading coefficient zero: the cubic (x - 1)(x - 2)(x + 3) and the quadratic (x - 4)(x + 1).
    got = np.sort(_core.solve_quartic_real(0.0, *np.poly([1, 2, -3])))
    np.testing.assert_allclose(got, [-3, 1, 2], atol=1e-12)
    got = np.sort(_core.solve_quartic_real(0.0, 0.0, *np.poly([4, -1])))
    np.testing.assert_allclose(got, [-1, 4], atol=1e-12)
    assert _core.solve_quartic_real(1.0, 0.0, 1.0, 0.0, 1.0) == []  # x^4 + x^2 + 1 > 0
