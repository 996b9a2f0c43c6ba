"""The package's architecture, checked: layers that only import downwards, no import circle, every
module importable on its own, and no module longer than ~500 lines without a stated reason."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "radsfm"

# Lower layers never import higher ones (not even inside a function). Within a layer, imports are
# allowed but must not form a circle. The first matching prefix gives a module's layer.
LAYERS: list[tuple[str, ...]] = [
    ("radsfm", "radsfm._core", "radsfm._testing", "radsfm.errors"),
    (
        "radsfm.cameras",
        "radsfm.rational",
        "radsfm.geometry",
        "radsfm.engine",
        "radsfm.pointclouds",
        "radsfm.report",
    ),
    ("radsfm.config",),
    ("radsfm.io.colmap", "radsfm.io", "radsfm.two_view"),
    ("radsfm.io.run",),
    (
        "radsfm.retriangulate",
        "radsfm.localize",
        "radsfm.known_rotation",
        "radsfm.synthetic",
        "radsfm.datasets",
        "radsfm.baselines",
    ),
    ("radsfm.refine",),  # chains the commands
    ("radsfm.batch", "radsfm.demo", "radsfm.bench"),
    ("radsfm.cli",),
]
MAX_LINES = 500
LONG_REASON = "Long module:"  # the docstring phrase that states why a module is longer


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py")) if "csrc" not in p.parts}


def layer_of(name: str) -> int:
    best, best_len = -1, -1
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (name == p or name.startswith(p + ".")) and len(p) > best_len:
                best, best_len = i, len(p)
    assert best >= 0, f"{name} is in no layer of tests/test_architecture.py"
    return best


def imports_of(name: str) -> set[str]:
    """radsfm modules imported anywhere in the module (top level or inside functions)."""
    tree = ast.parse(MODULES[name].read_text())
    is_pkg = MODULES[name].name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("radsfm"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("radsfm"):
                continue
            out.add(mod)
            for a in node.names:
                if f"{mod}.{a.name}" in MODULES:
                    out.add(f"{mod}.{a.name}")
    # A module's own ancestors (its package __init__) are not dependencies.
    return {m for m in out if m in MODULES and not name.startswith(m + ".") and m != name}


GRAPH = {name: imports_of(name) for name in MODULES}


def test_every_module_is_in_a_layer_and_imports_only_downwards():
    bad = []
    for name, deps in GRAPH.items():
        for dep in deps:
            if layer_of(dep) > layer_of(name):
                bad.append(f"{name} (layer {layer_of(name)}) imports {dep} (layer {layer_of(dep)})")
    assert not bad, "imports that run back up:\n" + "\n".join(sorted(bad))


def test_no_import_circle():
    # Tarjan-free: repeatedly strip modules without remaining dependencies; what is left is cyclic.
    deps = {n: set(d) for n, d in GRAPH.items()}
    changed = True
    while changed:
        changed = False
        for n in [n for n, d in deps.items() if not d]:
            del deps[n]
            for d in deps.values():
                d.discard(n)
            changed = True
    assert not deps, "import circle among: " + ", ".join(sorted(deps))


def test_every_module_imports_on_its_own():
    """Each module imported first, in one interpreter whose radsfm modules are cleared in between
    (third-party packages stay loaded, so this takes seconds): an import order dependence fails."""
    code = (
        "import importlib, sys\n"
        "failed = []\n"
        "for name in sys.argv[1:]:\n"
        "    for m in [m for m in sys.modules if m == 'radsfm' or m.startswith('radsfm.')]:\n"
        "        if not m.startswith('radsfm._'):\n"
        "            del sys.modules[m]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as e:\n"
        "        failed.append(f'{name}: {type(e).__name__}: {e}')\n"
        "print('\\n'.join(failed))\n"
        "sys.exit(1 if failed else 0)\n"
    )
    names = [n for n in MODULES if n != "radsfm.cli.__main__"]
    r = subprocess.run(
        [sys.executable, "-c", code, *names], capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_length_has_a_reason(name):
    path = MODULES[name]
    n = len(path.read_text().splitlines())
    if n <= MAX_LINES:
        return
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    assert LONG_REASON in doc, (
        f"{path.relative_to(PACKAGE.parent)} has {n} lines (> {MAX_LINES}): split it, or state "
        f"why in its docstring ('{LONG_REASON} ...')"
    )


CLIENT_TOP_LEVEL = {"pyproject.toml", "radsfm", "tests", "data-scripts", "configs", "README.md"}


def test_top_level_is_the_clients_list():
    """What git tracks at the top level: the client's list, .ci/ and dot-files only."""
    repo = PACKAGE.parent
    r = subprocess.run(["git", "ls-files"], cwd=repo, capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("not a git checkout")
    top = {line.split("/")[0] for line in r.stdout.splitlines() if line}
    extra = sorted(t for t in top - CLIENT_TOP_LEVEL if not t.startswith("."))
    assert not extra, f"outside the client's top-level layout: {extra}"
