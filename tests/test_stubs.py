"""The committed type stubs radsfm/_core.pyi and radsfm/_testing.pyi are what nanobind's stubgen
makes of the built extension modules (so they cannot drift from the bindings). After changing a
binding, regenerate them with

    python -m nanobind.stubgen -m radsfm._core -o radsfm/_core.pyi
    python -m nanobind.stubgen -m radsfm._testing -o radsfm/_testing.pyi
"""

import subprocess
import sys
from pathlib import Path

import pytest

import radsfm

pytest.importorskip("nanobind.stubgen")

PACKAGE = Path(radsfm.__file__).parent


@pytest.mark.parametrize("module", ["_core", "_testing"])
def test_stub_matches_module(module, tmp_path):
    out = tmp_path / f"{module}.pyi"
    subprocess.run(
        [sys.executable, "-m", "nanobind.stubgen", "-q", "-m", f"radsfm.{module}", "-o", str(out)],
        check=True,
    )
    committed = PACKAGE / f"{module}.pyi"
    assert committed.exists(), f"{committed} is missing: generate it with nanobind.stubgen"
    assert out.read_text() == committed.read_text(), (
        f"{committed.name} is out of date: python -m nanobind.stubgen -m radsfm.{module} "
        f"-o radsfm/{module}.pyi"
    )


def test_py_typed_marker():
    assert (PACKAGE / "py.typed").exists()
