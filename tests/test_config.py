"""radsfm.config: the committed configs/default.yaml, precedence, section keys and errors."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
import yaml

from radsfm.config import (
    Config,
    ConfigError,
    DemoConfig,
    ITDConfig,
    RetriangulateConfig,
    default_yaml,
    load_config,
    to_dict,
)

DEFAULT_YAML = Path(__file__).resolve().parents[1] / "configs" / "default.yaml"
REGENERATE = "regenerate it with `python -m radsfm.config > configs/default.yaml`"


def _fields(obj, prefix=""):
    """(dotted name, field, value) of every option, recursively."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        yield f"{prefix}{f.name}", f, value
        if dataclasses.is_dataclass(value):
            yield from _fields(value, f"{prefix}{f.name}.")


# --- configs/default.yaml -----------------------------------------------------------------------


def test_default_yaml_parses_to_the_defaults():
    assert yaml.safe_load(DEFAULT_YAML.read_text()) == to_dict(Config()), REGENERATE


def test_default_yaml_is_generated():
    assert DEFAULT_YAML.read_text() == default_yaml(), REGENERATE


def test_default_yaml_loads_as_a_config_file():
    assert load_config(DEFAULT_YAML) == Config()


def test_every_option_has_a_help_comment():
    for name, f, _ in _fields(Config()):
        assert f.metadata.get("help", "").strip(), f"option {name} has no help text"
    # In the file: every key line is directly preceded by a non-empty comment at its indentation.
    lines = DEFAULT_YAML.read_text().splitlines()
    keys = 0
    for k, line in enumerate(lines):
        m = re.match(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*):", line)
        if not m:
            continue
        keys += 1
        assert k > 0, line
        comment = re.match(rf"^{m.group(1)}# (\S.*)$", lines[k - 1])
        assert comment, f"key {m.group(2)!r} (line {k + 1}) has no help comment above it"
    assert keys == len(list(_fields(Config())))


def test_configs_are_frozen():
    cfg = Config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.retriangulate.max_error = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.retriangulate.itd.max_iterations = 1  # type: ignore[misc]


# --- precedence and sections --------------------------------------------------------------------


def test_precedence_defaults_file_set(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text(
        "retriangulate:\n  max_error: 3.0\n  max_pairs: 5\n  itd:\n    eps1: 1.0e-8\n"
        "demo:\n  num_points: 100\n"
    )
    cfg = load_config(
        f,
        ["max_pairs=6", "retriangulate.itd.max_iterations=4", "max_pairs=7"],
        section="retriangulate",
    )
    r = cfg.retriangulate
    assert r.max_error == 3.0  # file over default
    assert r.max_pairs == 7  # --set over file, the last --set wins
    assert r.itd.eps1 == 1e-8 and r.itd.max_iterations == 4  # nested: file and --set merge
    assert r.itd.lambda_solver == ITDConfig().lambda_solver  # untouched nested default
    assert cfg.demo == dataclasses.replace(DemoConfig(), num_points=100)
    # Everything else is the default.
    assert (
        dataclasses.replace(r, max_error=4.0, max_pairs=30, itd=ITDConfig())
        == RetriangulateConfig()
    )


def test_empty_file_and_no_overrides_give_defaults(tmp_path):
    f = tmp_path / "empty.yaml"
    f.write_text("# nothing\n")
    assert load_config(f) == Config()
    assert load_config() == Config()


def test_round_trip_through_yaml(tmp_path):
    cfg = load_config(
        None,
        [
            "method=dlt",
            "refine=false",
            "itd.lambda_solver=quartic",
            "demo.camera_model=OPENCV_FISHEYE",
            "threads=3",
        ],
        section="retriangulate",
    )
    f = tmp_path / "dump.yaml"
    f.write_text(yaml.safe_dump(to_dict(cfg)))
    assert load_config(f) == cfg


def test_bare_keys_resolve_in_the_section():
    cfg = load_config(None, ["seed=3", "num_points=10"], section="demo")
    assert cfg.demo.seed == 3 and cfg.demo.num_points == 10
    assert cfg.retriangulate.seed == 0  # the other section's 'seed' is untouched
    cfg = load_config(
        None, ["seed=4", "itd.max_iterations=3", "demo.seed=5"], section="retriangulate"
    )
    assert cfg.retriangulate.seed == 4 and cfg.retriangulate.itd.max_iterations == 3
    assert cfg.demo.seed == 5  # a qualified key reaches another section
    with pytest.raises(ConfigError, match="unknown config key 'retriangulate.num_points'"):
        load_config(None, ["num_points=3"], section="retriangulate")
    with pytest.raises(ConfigError, match="unknown config key 'seed'"):
        load_config(None, ["seed=3"])  # no section: bare keys are top level


def test_set_values_are_yaml_scalars():
    r = load_config(
        None,
        [
            "max_error=2",
            "refine=no",
            "plots=False",
            "itd.eps1=1e-12",
            "itd.eps2=0",
            "min_tri_angle=.5",
            "method= lindstrom",
        ],
        section="retriangulate",
    ).retriangulate
    assert r.max_error == 2.0 and isinstance(r.max_error, float)
    assert r.refine is False and r.plots is False
    assert r.itd.eps1 == 1e-12  # YAML 1.1 reads 1e-12 (no dot) as a string; accepted
    assert r.itd.eps2 == 0.0 and isinstance(r.itd.eps2, float)
    assert r.min_tri_angle == 0.5
    assert r.method == "lindstrom"


# --- errors -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "item, key, words",
    [
        ("max_error=abc", "retriangulate.max_error", "must be a number"),
        ("max_error=true", "retriangulate.max_error", "must be a number"),
        ("max_error=", "retriangulate.max_error", "must be a number"),
        ("threads=1.5", "retriangulate.threads", "must be an integer"),
        ("threads=true", "retriangulate.threads", "must be an integer"),
        ("max_pairs=1e3", "retriangulate.max_pairs", "must be an integer"),
        ("refine=3", "retriangulate.refine", "must be true or false"),
        ("refine=maybe", "retriangulate.refine", "must be true or false"),
        ("method=3", "retriangulate.method", "must be a string"),
        ("itd.max_iterations=x", "retriangulate.itd.max_iterations", "must be an integer"),
        ("itd=3", "retriangulate.itd", "must be a mapping"),
        ("max_error={a: 1}", "retriangulate.max_error", "must be a number"),
        ("demo.seed=[1]", "demo.seed", "must be an integer"),
    ],
)
def test_type_errors_name_the_key(item, key, words):
    with pytest.raises(ConfigError) as e:
        load_config(None, [item], section="retriangulate")
    assert key in str(e.value) and words in str(e.value)


@pytest.mark.parametrize(
    "item, key",
    [
        ("max_error=0", "retriangulate.max_error"),
        ("max_error=-1", "retriangulate.max_error"),
        ("max_error=nan", "retriangulate.max_error"),
        ("max_error=.nan", "retriangulate.max_error"),
        ("min_tri_angle=90", "retriangulate.min_tri_angle"),
        ("min_tri_angle=inf", "retriangulate.min_tri_angle"),
        ("threads=-2", "retriangulate.threads"),
        ("seed=-1", "retriangulate.seed"),
        ("max_pairs=0", "retriangulate.max_pairs"),
        ("method=colmap", "retriangulate.method"),
        ("itd.lambda_solver=bisection", "itd.lambda_solver"),
        ("itd.max_iterations=0", "itd.max_iterations"),
        ("itd.eps1=0", "itd.eps1"),
        ("demo.num_images=1", "num_images"),
    ],
)
def test_invalid_values_name_the_key(item, key):
    with pytest.raises(ConfigError, match=re.escape(key)):
        load_config(None, [item], section="retriangulate")


def test_unknown_keys_name_the_key(tmp_path):
    for item, key in (
        ("nope=1", "retriangulate.nope"),
        ("itd.nope=1", "retriangulate.itd.nope"),
        ("retriangulate.itd.nope.deeper=1", "retriangulate.itd.nope"),
        ("demo.nope=1", "demo.nope"),
    ):
        with pytest.raises(ConfigError, match=re.escape(f"unknown config key '{key}'")):
            load_config(None, [item], section="retriangulate")
    f = tmp_path / "c.yaml"
    for text, key in (
        ("retriangulate:\n  max_eror: 3\n", "retriangulate.max_eror"),
        ("retriangulate:\n  itd:\n    epsilon: 1\n", "retriangulate.itd.epsilon"),
        ("colmap:\n  x: 1\n", "colmap"),
    ):
        f.write_text(text)
        with pytest.raises(ConfigError, match=re.escape(f"unknown config key '{key}'")):
            load_config(f)


def test_set_syntax_error():
    with pytest.raises(ConfigError, match="--set expects key=value, got 'max_error'"):
        load_config(None, ["max_error"], section="retriangulate")


def test_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file .*missing.yaml"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("retriangulate:\n  max_error: [1, 2\n  refine: true\n")
    with pytest.raises(ConfigError) as e:
        load_config(bad)
    msg = str(e.value)
    assert "bad.yaml" in msg and "not valid YAML" in msg and "line" in msg
    assert "\n" not in msg  # one line, for the CLI
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="binary.yaml"):
        load_config(binary)
    for text, where in (
        ("- 1\n- 2\n", "config"),
        ("retriangulate: 3\n", "retriangulate"),
        ("retriangulate:\n  itd: 5\n", "retriangulate.itd"),
    ):
        bad.write_text(text)
        with pytest.raises(ConfigError, match=re.escape(f"{where} must be a mapping")):
            load_config(bad)


@pytest.mark.parametrize(
    "item, key",
    [
        ("demo.camera_model=FOO", "demo.camera_model"),
        ("demo.noise_px=-1", "demo.noise_px"),
        ("demo.noise_px=.nan", "demo.noise_px"),
        ("demo.distortion_error=inf", "demo.distortion_error"),
        ("demo.point_init_noise=-0.1", "demo.point_init_noise"),
        ("demo.outlier_ratio=1.5", "demo.outlier_ratio"),
    ],
)
def test_invalid_demo_values_name_the_key(item, key):
    with pytest.raises(ConfigError, match=re.escape(key)):
        load_config(None, [item], section="demo")
    assert (
        load_config(
            None, ["camera_model=OPENCV_FISHEYE", "outlier_ratio=0"], section="demo"
        ).demo.camera_model
        == "OPENCV_FISHEYE"
    )
