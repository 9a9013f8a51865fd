"""Every torch tensor factory in ``src/`` names its device: a tensor made on the CPU by default inside a CUDA run is
the device bug a GPU finds first (and only on the GPU). A factory's result that becomes a module's parameter or
buffer (``nn.Parameter(torch.zeros(...))``, ``register_buffer(name, torch.ones(...))``) moves with the module and is
exempt; a host-side tensor says ``device="cpu"``."""

from __future__ import annotations

import ast
from pathlib import Path

FACTORIES = {
    "zeros", "ones", "empty", "full", "arange", "linspace", "logspace", "eye", "rand", "randn", "randint",
    "randperm", "tensor", "as_tensor", "tril_indices", "triu_indices",
}  # fmt: skip
"""torch functions that make a tensor on the default (CPU) device unless told otherwise."""


def _module_owned(node: ast.AST, parents: dict[ast.AST, ast.AST]) -> bool:
    """Whether ``node`` is an argument of ``nn.Parameter(...)`` or ``<module>.register_buffer(...)``."""
    parent = parents.get(node)
    if not isinstance(parent, ast.Call) or node not in parent.args:
        return False
    func = parent.func
    name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
    return name in ("Parameter", "register_buffer")


def factories_without_device(path: Path, root: Path) -> list[str]:
    """``<file>:<line>: torch.<factory>(...) without device=`` for each such call in the file at ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    found = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
            continue
        if node.func.attr not in FACTORIES or not (
            isinstance(node.func.value, ast.Name) and node.func.value.id == "torch"
        ):
            continue
        if any(k.arg == "device" for k in node.keywords) or _module_owned(node, parents):
            continue
        found.append(f"{path.relative_to(root)}:{node.lineno}: torch.{node.func.attr}(...) without device=")
    return found


def test_every_tensor_factory_in_src_names_its_device(repo_root):
    found = [line for p in sorted((repo_root / "src").rglob("*.py")) for line in factories_without_device(p, repo_root)]
    assert not found, "\n".join(found)


def test_the_check_names_a_planted_cpu_tensor_and_passes_module_owned_ones(tmp_path):
    planted = tmp_path / "planted.py"
    planted.write_text(
        "import torch\n"
        "from torch import nn\n"
        "def step(x):\n"
        "    bonus = torch.zeros(x.shape[0])\n"  # the bug: a CPU tensor beside a CUDA one
        "    return x + bonus + torch.ones(3, device=x.device)\n"
        "class M(nn.Module):\n"
        "    def __init__(self):\n"
        "        super().__init__()\n"
        "        self.w = nn.Parameter(torch.zeros(3))\n"
        "        self.register_buffer('b', torch.ones(3))\n"
        "        self.table = torch.tensor([1.0], device='cpu')\n"
    )
    assert factories_without_device(planted, tmp_path) == ["planted.py:4: torch.zeros(...) without device="]
