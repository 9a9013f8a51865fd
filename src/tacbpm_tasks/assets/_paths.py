"""Where the robot and object assets live.

In a source checkout (``pip install -e .``) they are the top-level ``robots/`` and ``objects/``
folders; a wheel ships them inside the package as ``tacbpm_tasks/_data``. ``TACBPM_ASSETS`` overrides
both (a folder holding ``robots/`` and ``objects/``).
"""

from __future__ import annotations

import os
from pathlib import Path


def asset_root() -> Path:
    """Folder that holds ``robots/`` and ``objects/``.

    Raises:
        FileNotFoundError: If no candidate folder has both.
    """
    here = Path(__file__).resolve()
    candidates = []
    if os.environ.get("TACBPM_ASSETS"):
        candidates.append(Path(os.environ["TACBPM_ASSETS"]))
    candidates += [here.parents[1] / "_data", here.parents[3]]
    for root in candidates:
        if (root / "robots").is_dir() and (root / "objects").is_dir():
            return root
    raise FileNotFoundError(
        "tacbpm assets not found: looked for robots/ and objects/ in " + ", ".join(str(c) for c in candidates)
    )


def read_yaml(path: Path) -> object:
    """A YAML file's data (safe loading); malformed YAML is a ValueError naming the file, line and problem.

    Raises:
        ValueError: If the file is not valid YAML.
    """
    import yaml

    try:
        return yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ValueError(f"{path}: not valid YAML ({where}{problem}); fix the file") from None
