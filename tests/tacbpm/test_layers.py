"""The package rules, checked on the source: tacbpm sees the simulation only through tacbpm_tasks' face,
imports only go down the layers, and importing a package does no heavy work."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
SIMULATOR = ("newton", "warp", "mujoco", "mujoco_warp")
LAYERS = [
    "files",
    "checkpoints",
    "zoo",
    "memory",
    "distributed",
    "wrappers",
    "logging",
    "models",
    "config",
    "config_io",
    "algorithms",
    "runners",
    "runs",
    "eval",
    "deploy",
]
LAYERS += ["cli"]
"""tacbpm's layers (folders and top-level modules), bottom to top: a module may import its own and those below."""


def layer(path: Path) -> str:
    """The layer of a module of tacbpm: its folder, or its own name for a top-level module."""
    parts = path.relative_to(SRC / "tacbpm").parts
    return parts[0] if len(parts) > 1 else parts[0].removesuffix(".py")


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


def past_the_face(source: str, face: set[str]) -> list[str]:
    """What a module of tacbpm reaches of the simulation other than ``tacbpm_tasks``' face (its ``__all__``)."""
    bad = []
    for node in ast.walk(ast.parse(source)):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
            if node.module == "tacbpm_tasks":  # `from tacbpm_tasks import envs` reaches a submodule
                bad += [f"{node.lineno}: tacbpm_tasks.{a.name}" for a in node.names if a.name not in face]
        for name in names:
            top = name.split(".")[0]
            if top in SIMULATOR or (top == "tacbpm_tasks" and name != "tacbpm_tasks"):
                bad.append(f"{node.lineno}: {name}")
    return bad


def private_env_reads(source: str) -> list[str]:
    """``env._x`` (or ``self.env._x``) in a module of tacbpm: reads past the environment's public contract."""
    bad = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            base = node.value
            name = base.id if isinstance(base, ast.Name) else base.attr if isinstance(base, ast.Attribute) else ""
            if name in ("env", "run_env"):
                bad.append(f"{node.lineno}: {name}.{node.attr}")
    return bad


def env_reads(source: str) -> list[tuple[int, str]]:
    """(line, attribute) of every read of an environment (``env.x``, ``run_env.x``, ``self.env.x``)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Attribute):
            continue
        base = node.value
        named = isinstance(base, ast.Name) and base.id in ("env", "run_env")
        own = isinstance(base, ast.Attribute) and base.attr == "env" and isinstance(base.value, ast.Name)
        if named or (own and base.value.id == "self"):
            out.append((node.lineno, node.attr))
    return out


def contract_members() -> set[str]:
    """What :class:`tacbpm_tasks.TaskEnv` and :class:`tacbpm_tasks.CommandEnv` name."""
    from tacbpm_tasks import CommandEnv, TaskEnv

    names = set()
    for proto in (TaskEnv, CommandEnv):
        names |= set(getattr(proto, "__annotations__", {})) | {n for n in vars(proto) if not n.startswith("_")}
    return names


def reads_past_the_contract(source: str, members: set[str]) -> list[str]:
    return [f"{line}: env.{attr}" for line, attr in env_reads(source) if attr not in members]


def test_the_method_reads_only_what_the_task_env_contract_names():
    members = contract_members()
    bad = [
        f"{p.relative_to(SRC)}:{b}" for p in method_modules() for b in reads_past_the_contract(p.read_text(), members)
    ]
    assert bad == [], "tacbpm reads environments through TaskEnv (tacbpm_tasks/contract.py) only:\n" + "\n".join(bad)


def test_the_checks_catch_what_they_are_for():
    import tacbpm_tasks

    face = set(tacbpm_tasks.__all__)
    assert past_the_face("from tacbpm_tasks import envs", face) == ["1: tacbpm_tasks.envs"]
    assert past_the_face("import tacbpm_tasks.envs.base", face) == ["1: tacbpm_tasks.envs.base"]
    assert past_the_face("def f():\n    import warp as wp", face) == ["2: warp"]
    assert past_the_face("from tacbpm_tasks import make, EnvCfg", face) == []
    assert private_env_reads("env._reset_envs(mask)") == ["1: env._reset_envs"]
    assert private_env_reads("x = self.env._obs") == ["1: env._obs"]
    assert private_env_reads("env.reset(mask); env.__class__; other._x") == []
    members = contract_members()
    assert {"snapshot", "taxel_grid", "set_command", "rng", "get_observations", "num_envs"} <= members
    planted = "def f(env):\n    q = env.scene.joint_q\n    return self.env.object_pos, run_env.step, args.env.scene"
    assert reads_past_the_contract(planted, members) == ["2: env.scene", "3: env.object_pos"]


def test_the_method_never_imports_the_simulator_or_tacbpm_tasks_internals():
    import tacbpm_tasks

    face = set(tacbpm_tasks.__all__)
    bad = [f"{p.relative_to(SRC)}:{b}" for p in method_modules() for b in past_the_face(p.read_text(), face)]
    assert bad == [], "tacbpm must import only `tacbpm_tasks` (its face, __all__):\n" + "\n".join(bad)


def test_the_method_reads_no_private_env_attribute():
    bad = [f"{p.relative_to(SRC)}:{b}" for p in method_modules() for b in private_env_reads(p.read_text())]
    assert bad == [], "tacbpm reads environments through their public contract (TaskEnv):\n" + "\n".join(bad)


def test_every_module_of_the_method_is_in_a_layer():
    assert sorted({layer(p) for p in method_modules()} - {"__init__"}) == sorted(LAYERS)


def test_imports_go_down_the_layers():
    bad = []
    for path in method_modules():
        if layer(path) == "__init__":
            continue
        level = LAYERS.index(layer(path))
        for line, name in imports(path):
            sub = name.split(".")
            if sub[0] == "tacbpm" and len(sub) > 1 and LAYERS.index(sub[1]) > level:
                bad.append(f"{path.relative_to(SRC)}:{line}: {name}")
    assert bad == [], f"imports up the layers ({' -> '.join(LAYERS)}):\n" + "\n".join(bad)


def test_the_tasks_never_import_the_method():
    bad = [
        f"{p.relative_to(SRC)}:{line}: {name}"
        for p in sorted((SRC / "tacbpm_tasks").rglob("*.py"))
        for line, name in imports(p)
        if name.split(".")[0] == "tacbpm"
    ]
    assert bad == []


TASK_RULES = {
    "tacbpm_tasks/config.py": ("tacbpm_tasks.mdp", "tacbpm_tasks.envs", "tacbpm_tasks.sim", "tacbpm_tasks.registry"),
    "tacbpm_tasks/assets/mesh_objects.py": ("tacbpm_tasks.assets.objects",),
}
"""Modules of tacbpm_tasks and what they must not import: the config is pure schema (reward terms are checked
where the env builds them), and the catalog imports the mesh-file objects, never the other way."""


def reaches(source: str, banned: tuple[str, ...]) -> list[str]:
    """Every import of ``source`` (at any depth: a function-level import counts) of a banned module or below it."""

    def hit(name: str) -> bool:
        return any(name == b or name.startswith(f"{b}.") for b in banned)

    bad = []
    for node in ast.walk(ast.parse(source)):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = [f"{node.module}.{a.name}" for a in node.names]  # `from pkg import module` reaches pkg.module
            names = [node.module] if hit(node.module) else subs
        bad += [f"{node.lineno}: {n}" for n in names if hit(n)]
    return bad


def test_the_import_rules_of_the_tasks_catch_what_they_are_for():
    banned = ("tacbpm_tasks.assets.objects",)
    assert reaches("def f():\n    from tacbpm_tasks.assets.objects import ObjectSpec", banned) == [
        "2: tacbpm_tasks.assets.objects"
    ]
    assert reaches("from tacbpm_tasks.assets import objects", banned) == ["1: tacbpm_tasks.assets.objects"]
    assert reaches("from tacbpm_tasks.mdp.rewards import check_reward_terms", ("tacbpm_tasks.mdp",)) == [
        "1: tacbpm_tasks.mdp.rewards"
    ]
    assert reaches("from tacbpm_tasks.assets import objects_extra, _paths", banned) == []


@pytest.mark.parametrize("module", sorted(TASK_RULES))
def test_low_modules_of_the_tasks_import_nothing_above_them(module):
    bad = reaches((SRC / module).read_text(), TASK_RULES[module])
    assert bad == [], f"{module} must not import {TASK_RULES[module]}:\n" + "\n".join(bad)


@pytest.mark.parametrize("package", ["tacbpm", "tacbpm_tasks"])
def test_importing_a_package_loads_no_simulator(package):
    code = f"import sys, {package}; print(sorted(m for m in sys.modules if m.split('.')[0] in {SIMULATOR!r}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
