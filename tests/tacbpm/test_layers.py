"""The package rules, checked on the source: tacbpm sees the simulation only through tacbpm_tasks' face,
imports only go down the layers, and importing a package does no heavy work."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
SIMULATOR = ("newton", "warp", "mujoco", "mujoco_warp")
LAYERS = ["models", "algorithms", "runners", "cli"]
"""tacbpm's layers, bottom to top: a module may import its own layer and those below."""


def imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


def method_modules():
    return sorted((SRC / "tacbpm").rglob("*.py"))


def test_the_method_never_imports_the_simulator_or_tacbpm_tasks_internals():
    bad = []
    for path in method_modules():
        for line, name in imports(path):
            top = name.split(".")[0]
            if top in SIMULATOR or (top == "tacbpm_tasks" and name != "tacbpm_tasks"):
                bad.append(f"{path.relative_to(SRC)}:{line}: {name}")
    assert bad == [], "tacbpm must import only `tacbpm_tasks` (its face):\n" + "\n".join(bad)


def test_imports_go_down_the_layers():
    bad = []
    for path in method_modules():
        parts = path.relative_to(SRC / "tacbpm").parts
        if parts[0] not in LAYERS:
            continue
        level = LAYERS.index(parts[0])
        for line, name in imports(path):
            sub = name.split(".")
            if sub[0] == "tacbpm" and len(sub) > 1 and sub[1] in LAYERS and LAYERS.index(sub[1]) > level:
                bad.append(f"{path.relative_to(SRC)}:{line}: {name}")
    assert bad == [], "imports up the layers (models -> algorithms -> runners -> cli):\n" + "\n".join(bad)


def test_the_tasks_never_import_the_method():
    bad = [
        f"{p.relative_to(SRC)}:{line}: {name}"
        for p in sorted((SRC / "tacbpm_tasks").rglob("*.py"))
        for line, name in imports(p)
        if name.split(".")[0] == "tacbpm"
    ]
    assert bad == []


@pytest.mark.parametrize("package", ["tacbpm", "tacbpm_tasks"])
def test_importing_a_package_loads_no_simulator(package):
    code = f"import sys, {package}; print(sorted(m for m in sys.modules if m.split('.')[0] in {SIMULATOR!r}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
