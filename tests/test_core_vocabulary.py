"""The vocabulary the C++ core exports so that Python need not repeat it: the catalogue of named
rational radial models (`_core.rational_models()`), the track triangulator's status names
(`_core.track_status_names()`) and the option structs whose defaults are written once, in C++
(`_core.RansacOptions`, `_core.IpmOptions`, `_core.TrackTriangulationOptions`)."""

import re

import numpy as np
import pytest

from radsfm import _core

CODES = ["D10", "D20", "D30", "D33", "U01", "U10", "U02", "U03"]

W, H = 1600, 1200
PP = np.array([W / 2 - 7.0, H / 2 + 5.0])
SCALE = float(np.hypot(W, H) / 2)
F = 1300.0


def test_catalogue_codes_and_fields():
    models = _core.rational_models()
    assert [m.code for m in models] == CODES
    for m in models:
        assert isinstance(m, _core.RationalModelInfo)
        kind, np_, nd = re.fullmatch(r"([DU])(\d)(\d)", m.code).groups()
        assert m.kind == kind
        assert (m.num_mu, m.num_lambda) == (int(np_), int(nd))
        assert m.name == f"{kind}({np_},{nd})"
        assert m.minimal_sample == 2 + m.num_mu + m.num_lambda
        assert m.code in repr(m)


def test_catalogue_fields_are_read_only():
    m = _core.rational_models()[0]
    with pytest.raises(AttributeError):
        m.code = "D99"


def _scene(rng, code, n=120):
    """Points in front of a camera, projected with a mild distortion of the model `code`."""
    info = {m.code: m for m in _core.rational_models()}[code]
    sign = -1.0 if info.kind == "D" else 1.0
    mu = [sign * 0.05 / (k + 1) ** 2 for k in range(info.num_mu)]
    lam = [-sign * 0.05 / (k + 1) ** 2 for k in range(info.num_lambda)]
    R = np.eye(3)
    t = np.array([0.1, -0.2, 0.3])
    p = rng.uniform(-0.5, 0.5, size=(n, 2)) * np.array([W / 2, H / 2]) / F
    z = rng.uniform(4, 10, size=n)
    Xw = np.column_stack([p * z[:, None], z]) - t
    x, ok = _core.project_radial(Xw, R, t, F, mu, lam, code, PP)
    assert ok.all()
    return x + rng.normal(size=x.shape) * 0.3, Xw


@pytest.mark.parametrize("code", CODES)
def test_each_code_is_accepted_by_localize_radial(code):
    x, X = _scene(np.random.default_rng(3), code)
    r = _core.localize_radial(x, X, PP, SCALE, code, seed=1, max_iterations=200)
    assert r["model"] == code
    assert "unknown model" not in r["message"]
    assert r["success"]
    assert len(r["mu"]) + len(r["lambda"]) == sum(int(c) for c in code[1:])


def test_unknown_code_lists_the_catalogue():
    x, X = _scene(np.random.default_rng(0), "D20")
    r = _core.localize_radial(x, X, PP, SCALE, "D99")
    assert not r["success"]
    assert ", ".join(CODES) in r["message"]


def test_track_status_names():
    assert _core.track_status_names() == [
        "ok",
        "too_short",
        "no_valid_pair",
        "too_few_inliers",
        "small_angle",
        "refine_failed",
    ]


def test_ransac_options_defaults():
    o = _core.RansacOptions()
    assert o.max_error == 12.0
    assert o.min_iterations == 100
    assert o.max_iterations == 10000
    assert o.confidence == 0.9999
    assert o.seed == 0
    assert o.lo is True
    assert o.final_refinement is True
    assert o.lo_max_rounds >= 1
    o.check()
    o.confidence = 1.5
    with pytest.raises(ValueError):
        o.check()


def test_localize_radial_defaults_are_ransac_options():
    """Without keywords, with a default RansacOptions and with the old literal defaults: the same
    result on a seeded synthetic instance (the defaults live in the C++ struct only)."""
    rng = np.random.default_rng(7)
    x, X = _scene(rng, "D20", n=200)
    out = rng.choice(len(x), 40, replace=False)
    x[out] = rng.uniform([0, 0], [W, H], size=(40, 2))
    plain = _core.localize_radial(x, X, PP, SCALE, "D20")
    opts = _core.localize_radial(x, X, PP, SCALE, "D20", options=_core.RansacOptions())
    literal = _core.localize_radial(
        x,
        X,
        PP,
        SCALE,
        "D20",
        max_error=12.0,
        min_iterations=100,
        max_iterations=10000,
        confidence=0.9999,
        seed=0,
        lo=True,
        refine=True,
    )
    for r in (opts, literal):
        assert r["success"] == plain["success"]
        assert r["iterations"] == plain["iterations"]
        assert r["num_inliers"] == plain["num_inliers"]
        np.testing.assert_array_equal(r["inliers"], plain["inliers"])
        assert r["f"] == plain["f"]
        np.testing.assert_array_equal(r["R"], plain["R"])
        assert r["mu"] == plain["mu"]


def test_localize_radial_options_and_keywords():
    rng = np.random.default_rng(8)
    x, X = _scene(rng, "U01", n=150)
    o = _core.RansacOptions()
    o.max_iterations = 150
    o.min_iterations = 150
    o.seed = 5
    a = _core.localize_radial(x, X, PP, SCALE, "U01", options=o)
    assert a["iterations"] == 150
    b = _core.localize_radial(
        x, X, PP, SCALE, "U01", min_iterations=150, max_iterations=150, seed=5
    )
    assert b["iterations"] == 150 and b["f"] == a["f"]
    # a keyword that is given overrides the options
    c = _core.localize_radial(
        x, X, PP, SCALE, "U01", options=o, max_iterations=120, min_iterations=120
    )
    assert c["iterations"] == 120
    bad = _core.RansacOptions()
    bad.min_iterations = 10
    bad.max_iterations = 5
    with pytest.raises(ValueError):
        _core.localize_radial(x, X, PP, SCALE, "U01", options=bad)


def test_ipm_options_defaults():
    o = _core.IpmOptions()
    assert o.max_iterations == 100
    assert o.tolerance == 1e-9
    assert o.verbose is False
    assert o.early_stop is False
    assert o.mehrotra_start is True
    assert o.refinement_steps == 8


def test_track_triangulation_options_expose_defaults():
    o = _core.TrackTriangulationOptions()
    assert o.method == "itd"
    assert o.max_error_px == 4.0
    assert o.min_tri_angle_deg == 1.5
    assert o.refine is True
    assert o.refine_max_iterations == 20
    assert o.refine_step_tolerance == 1e-10
    assert o.refine_cost_tolerance == 1e-12
    itd = _core.ITDOptions()
    assert itd.lambda_solver in ("halley", "newton", "quartic")
    o.check()
