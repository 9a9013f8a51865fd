"""The model zoo by name: ``--checkpoint zoo:teacher_sphere_0.5`` wherever a CLI takes a checkpoint.

The zoo is a folder of GPU-trained policies and ``manifest.yaml`` (file, task, object, training command,
commit, card, evaluation and SHA-256 of each entry; ``tools/zoo.py`` writes it). It is found, in order, at
``$TACBPM_ZOO``, in a source checkout's ``zoo/`` and in the installed package (``tacbpm/_zoo``, shipped in the
wheel while it is small). A name is a manifest entry (``teacher_sphere_0.5``,
``teachers_spheres/teacher_sphere_0.3``), or a folder of the zoo (``zoo:teachers_spheres``, for
``tacbpm-distill --teachers``). The scheme stays when the files move to release assets: only
:func:`zoo_root` changes.
"""

from __future__ import annotations

import os
import re
from collections.abc import Collection
from pathlib import Path

PREFIX = "zoo:"
"""What marks a zoo name where a path is expected."""
SHA256_RE = re.compile(r"[0-9a-f]{64}")


class ZooError(ValueError):
    """A zoo name, entry or file that is refused (unknown name, malformed manifest, a file that changed)."""


def zoo_root() -> Path:
    """The zoo folder: ``$TACBPM_ZOO``, a checkout's ``zoo/``, or the installed package's ``_zoo``.

    Raises:
        ZooError: If none of them holds a ``manifest.yaml``.
    """
    here = Path(__file__).resolve()
    candidates = [Path(os.environ["TACBPM_ZOO"])] if os.environ.get("TACBPM_ZOO") else []
    candidates += [here.parents[2] / "zoo", here.parent / "_zoo"]
    for root in candidates:
        if (root / "manifest.yaml").is_file():
            return root
    raise ZooError("no model zoo found: looked for manifest.yaml in " + ", ".join(map(str, candidates)))


def read_manifest(zoo: Path | None = None) -> dict[str, dict]:
    """``<zoo>/manifest.yaml`` (``{}`` when there is none), checked: entries by name, each naming its file.

    Raises:
        ZooError: If it is not YAML, not a mapping of names to entries, or an entry names no file.
    """
    import yaml

    from tacbpm.files import yaml_problem

    path = (zoo or zoo_root()) / "manifest.yaml"
    if not path.is_file():
        return {}
    try:
        manifest = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ZooError(f"{path}: not YAML ({yaml_problem(e)})") from None
    except UnicodeDecodeError as e:
        raise ZooError(f"{path}: not text ({e})") from None
    if manifest is None:
        return {}
    if not isinstance(manifest, dict):
        raise ZooError(f"{path}: not a mapping of policy names to entries (it holds a {type(manifest).__name__})")
    for name, entry in manifest.items():
        if not isinstance(name, str):
            raise ZooError(f"{path}: entry name {name!r} is not a string")
        if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
            raise ZooError(f"{path}: entry {name!r} is not a mapping that names its file")
        if "sha256" in entry and not SHA256_RE.fullmatch(str(entry["sha256"])):
            raise ZooError(f"{path}: entry {name!r} has sha256 {entry['sha256']!r}, not 64 hex digits")
    return manifest


def verify_files(manifest: dict[str, dict], zoo: Path | None = None, *, skip: Collection[str] = ()) -> None:
    """Every entry's file (but ``skip``'s) is there and, where its entry records one, has that SHA-256.

    Raises:
        ZooError: Naming the first missing or changed file.
    """
    from tacbpm.files import file_sha256

    zoo = zoo or zoo_root()
    for name, entry in sorted(manifest.items()):
        if name in skip:
            continue
        path = zoo / entry["file"]
        if not path.is_file():
            raise ZooError(f"{path}: missing (the file of manifest entry {name!r})")
        if "sha256" in entry and file_sha256(path) != entry["sha256"]:
            raise ZooError(f"{path}: its SHA-256 is not the one manifest entry {name!r} records (the file changed)")


def resolve(spec: str) -> str:
    """A path as given, or the file (folder) a ``zoo:<name>`` names, its SHA-256 checked.

    ``<name>`` is a manifest entry, an entry's last part when that is unique (``teacher_sphere_0.3`` for
    ``teachers_spheres/teacher_sphere_0.3``), or a folder of the zoo.

    Raises:
        ZooError: For an unknown name (the message lists the zoo's) or a file that changed.
    """
    if not spec.startswith(PREFIX):
        return spec
    name, zoo = spec[len(PREFIX) :], zoo_root()
    manifest = read_manifest(zoo)
    matches = [n for n in manifest if n == name] or [n for n in manifest if n.rpartition("/")[2] == name]
    if len(matches) == 1:
        verify_files({matches[0]: manifest[matches[0]]}, zoo)
        return str(zoo / manifest[matches[0]]["file"])
    if not matches and name and (zoo / name).is_dir():
        return str(zoo / name)
    known = ", ".join(sorted(manifest)) or "none"
    why = "names several entries" if matches else "is not in the zoo"
    raise ZooError(f"{spec}: {name!r} {why} ({zoo / 'manifest.yaml'}: {known})")


def resolve_list(specs: str) -> str:
    """:func:`resolve` over a comma list (``--teachers a,zoo:teachers_spheres``)."""
    return ",".join(resolve(s.strip()) for s in specs.split(",") if s.strip())
