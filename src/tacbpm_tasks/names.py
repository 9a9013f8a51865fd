"""Object sets and commands by name: what the method and the CLIs need without building any simulation."""

from __future__ import annotations

SPHERE_TEACHER_OBJECTS = tuple(f"sphere_{s / 10:.1f}" for s in range(3, 11))
"""The eight sphere specialists' objects, scales 0.3 … 1.0."""
MULTI_OBJECTS = ("block_03", "block_05", "bottle_01", "fruit_02", "trash_can_02")
"""The paper's Multi setting: one policy on five objects at once."""
AXIS_COMMANDS = ("+x", "-x", "+y", "-y", "+z", "-z")
"""The six signed axis commands of AxisRotation, in command-index order."""


def resolve_objects(obj: str) -> tuple[str, ...]:
    """Expand an object option: a catalog name, a comma list, ``multi`` or ``spheres`` (the teachers).

    A mesh file named relative to the working directory becomes its absolute path (its ``?key=value`` query
    kept), so a run records the file it used and resumes, evaluates or plays from any directory.
    """
    if obj == "multi":
        return MULTI_OBJECTS
    if obj == "spheres":
        return SPHERE_TEACHER_OBJECTS
    return tuple(_absolute_mesh(o.strip()) for o in obj.split(",") if o.strip())


def _absolute_mesh(name: str) -> str:
    """``name``, with a mesh file's relative path made absolute (catalog names as they are)."""
    from pathlib import Path

    from tacbpm_tasks.assets.mesh_objects import is_mesh_object

    path, sep, query = name.partition("?")
    if not is_mesh_object(name) or Path(path).is_absolute():
        return name
    return f"{Path(path).resolve()}{sep}{query}"
