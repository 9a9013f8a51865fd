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
