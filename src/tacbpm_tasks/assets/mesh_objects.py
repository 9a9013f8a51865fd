"""Your own objects: any mesh file (OBJ, STL, PLY, GLB/GLTF, OFF) as an object of every task.

An object is named in configs by its file, with optional properties as a query:
``my_mug.obj?scale=0.8&mass=0.12&friction=0.9`` (or ``density=`` [kg/m³] instead of the mass);
:func:`mesh_object` writes that name. The mesh is loaded with trimesh, centred on its bounding box,
scaled, and split into convex parts with CoACD unless it is convex already; the parts are cached
next to the mesh (``<stem>.parts/``, keyed by the file's hash, the scale and the threshold; in the user
cache, :func:`parts_cache_root`, when the mesh's folder is read-only), so only the first use pays for the
decomposition. The object then behaves like a catalog entry: longest-side cue, grasp caches
(``<stem>.grasps/``), strided multi-object worlds, evaluation rows named after the file. This module writes
that entry (:func:`mesh_object_entry`); the catalog module (``objects``) makes the ``ObjectSpec`` of it and
imports this one, never the other way.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from urllib.parse import parse_qsl, urlencode

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
"""File types an object name may point to."""
DEFAULT_DENSITY = 500.0
"""Density [kg/m³] when neither a mass nor a density is given (a light plastic or wooden object)."""
DECOMPOSITION_THRESHOLD = 0.05
"""CoACD's concavity threshold (smaller: more, tighter parts)."""
_PROPERTIES = {"scale": "> 0", "mass": "> 0", "density": "> 0", "friction": ">= 0"}
"""The properties a mesh object's name may set, and the range each must be in (finite)."""


SIZE_RANGE = (5e-3, 0.5)
"""Longest side [m] an object for a hand can have (after ``scale``): 5 mm to 0.5 m."""
MIN_THICKNESS = 5e-4
"""Smallest extent [m] along the thinnest axis: a flat sheet has no volume and no inside for the contacts."""
MAX_FACES = 200_000
"""Triangles a mesh may have (a 1.3 M-face scan took 337 s to split and overflowed the contact buffers)."""
UNIT_SCALES = {"millimetres": 0.001, "centimetres": 0.01, "inches": 0.0254}
"""Scales that turn a file written in other units into metres (what a wrong size suggests)."""


def _check_size(path: Path, scale: float, extent: float, thinnest: float) -> None:
    """Refuse an object no hand can hold: its longest side outside :data:`SIZE_RANGE`, or no thickness.

    Raises:
        ValueError: Naming the size and, for a file in other units, the ``scale`` that makes it plausible.
    """
    low, high = SIZE_RANGE
    if not low <= extent <= high:
        hint = next(
            (
                f"; if the file is in {units}, give {path.name}?scale={scale * s:g}"
                for units, s in UNIT_SCALES.items()
                if low <= extent * s <= high
            ),
            "",
        )
        raise ValueError(
            f"object mesh {path} is {extent:.4g} m across at scale {scale:g}, outside the {low * 1000:.0f} mm to "
            f"{high:g} m an object for a hand can be{hint}"
        )
    if thinnest < MIN_THICKNESS:
        raise ValueError(
            f"object mesh {path} is {thinnest * 1000:.3g} mm thick along its thinnest axis (at least "
            f"{MIN_THICKNESS * 1000:g} mm): a sheet has no inside for the contacts; give it a thickness"
        )


def is_mesh_object(name: str) -> bool:
    """Whether an object name is a mesh file (with or without a ``?key=value`` query)."""
    return Path(name.split("?", 1)[0]).suffix.lower() in MESH_SUFFIXES


def mesh_object(
    path: str | Path,
    *,
    scale: float = 1.0,
    mass: float | None = None,
    density: float | None = None,
    friction: float | None = None,
) -> str:
    """The object name of a mesh file with these properties (what ``object=`` and configs take).

    Args:
        path: Mesh file.
        scale: Factor on the file's units (the file is read in metres).
        mass: Mass [kg]; or ``density`` [kg/m³] (the mesh must then be watertight).
        density: Density [kg/m³], used when ``mass`` is not given.
        friction: Friction coefficient (default 0.8).
    """
    query = {k: v for k, v in (("scale", scale), ("mass", mass), ("density", density), ("friction", friction))}
    query = {k: v for k, v in query.items() if v is not None and not (k == "scale" and v == 1.0)}
    return f"{path}?{urlencode(query)}" if query else str(path)


def _parse(name: str) -> tuple[Path, dict[str, float]]:
    """(mesh file, properties) of a mesh object's name, every property checked: known, once, a number in range.

    Raises:
        ValueError: Naming the object and the key: unknown, given twice, not a number, or out of range.
    """
    path, _, query = name.partition("?")
    params: dict[str, float] = {}
    try:
        pairs = parse_qsl(query, strict_parsing=bool(query))
    except ValueError:
        raise ValueError(f"object '{name}': properties are key=value pairs joined by '&'") from None
    for key, text in pairs:
        if key not in _PROPERTIES:
            raise ValueError(f"object '{name}': unknown property '{key}' (use {', '.join(_PROPERTIES)})")
        if key in params:
            raise ValueError(f"object '{name}': property '{key}' is given twice")
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"object '{name}': property '{key}' must be a number, got '{text}'") from None
        bound = _PROPERTIES[key]
        if not (math.isfinite(value) and (value >= 0 if bound == ">= 0" else value > 0)):
            raise ValueError(f"object '{name}': property '{key}' must be {bound}, got {text}")
        params[key] = value
    return Path(path).expanduser(), params


def _write_obj(path: Path, vertices: object, faces: object) -> None:
    lines = [f"v {x:.7g} {y:.7g} {z:.7g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def parts_cache_root() -> Path:
    """Where convex parts go when the mesh's own folder cannot be written (a read-only share).

    ``$TACBPM_CACHE/parts``, else ``$XDG_CACHE_HOME/tacbpm/parts``, else ``~/.cache/tacbpm/parts``.
    """
    root = os.environ.get("TACBPM_CACHE")
    if root:
        return Path(root) / "parts"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tacbpm" / "parts"


def _cached_parts(folder: Path, key: dict) -> list[Path] | None:
    meta = folder / "parts.json"
    try:
        saved = json.loads(meta.read_text())
    except (OSError, ValueError):
        return None
    if saved.get("key") == key and all((folder / f).is_file() for f in saved.get("files", [])):
        return [folder / f for f in saved["files"]]
    return None


def _write_parts(folder: Path, pieces: list, key: dict) -> list[Path]:
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for i, (v, f) in enumerate(pieces):
        hull = trimesh.Trimesh(v, f).convex_hull  # exactly convex, outward faces
        name = f"part_{i:03d}.obj"
        _write_obj(folder / name, hull.vertices, hull.faces)
        files.append(name)
    (folder / "parts.json").write_text(json.dumps({"key": key, "files": files}, indent=1))  # last: complete
    return [folder / f for f in files]


def _convex_parts(mesh: object, source: Path, scale: float) -> list[Path]:
    """Convex pieces of ``mesh`` (already scaled and centred) as OBJ files, cached next to the source.

    Where the source's folder cannot be written (a read-only share), the parts go to the user cache
    (:func:`parts_cache_root`, keyed by the file's hash), and are found there next time.

    Raises:
        OSError: If neither folder can be written (naming both).
    """
    digest = hashlib.sha256(source.read_bytes()).hexdigest()[:16]
    key = {"source": digest, "scale": scale, "threshold": DECOMPOSITION_THRESHOLD}
    folders = (source.parent / f"{source.stem}.parts", parts_cache_root() / f"{source.stem}-{digest}")
    for folder in folders:
        found = _cached_parts(folder, key)
        if found is not None:
            return found
    if mesh.is_convex:
        pieces = [(mesh.vertices, mesh.faces)]
    else:
        import coacd

        coacd.set_log_level("error")
        pieces = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=DECOMPOSITION_THRESHOLD)
    try:
        return _write_parts(folders[0], pieces, key)
    except OSError as beside:
        try:
            return _write_parts(folders[1], pieces, key)
        except OSError as cache:
            raise OSError(
                f"cannot write the convex parts of {source}: {folders[0]} ({beside.strerror or beside}) nor "
                f"{folders[1]} ({cache.strerror or cache}); set TACBPM_CACHE to a writable folder"
            ) from None


def mesh_object_entry(name: str) -> dict:
    """The catalog entry of a mesh-file object name, with the fields of an ``objects/catalog.yaml`` entry.

    Family, scale, mass, friction, longest side, convex parts and tasks, which :mod:`tacbpm_tasks.assets.objects`
    turns into an ``ObjectSpec`` as it does the catalog's entries (and caches). Each call loads the mesh and
    decomposes it, or finds its cached parts.

    Raises:
        FileNotFoundError: If the file does not exist.
        ValueError: For an empty mesh, one of zero extent or with non-finite vertices, bad properties, or a
            density-based mass on a mesh that is not watertight (its volume is undefined: give ``mass``).
    """
    import numpy as np
    import trimesh

    path, params = _parse(name)
    if not path.is_file():
        raise FileNotFoundError(f"object mesh not found: {path}")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as err:  # trimesh raises many types for unreadable files
        raise ValueError(f"object mesh {path} could not be read: {err}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"object mesh {path} holds no triangles")
    if not np.isfinite(mesh.vertices).all():
        raise ValueError(f"object mesh {path} has non-finite vertices")
    scale = params.get("scale", 1.0)
    if not scale > 0:
        raise ValueError(f"object '{name}': scale must be > 0")
    if len(mesh.faces) > MAX_FACES:
        raise ValueError(
            f"object mesh {path} has {len(mesh.faces):,} faces, past the {MAX_FACES:,} the convex split and the "
            "contact pipeline handle in reasonable time: simplify it first (trimesh's "
            "simplify_quadric_decimation, or Blender's Decimate modifier)"
        )
    mesh.apply_scale(scale)
    extent = float(mesh.extents.max())
    if not extent > 1e-6:
        raise ValueError(f"object mesh {path} has zero extent (all vertices in one point or line)")
    _check_size(path, scale, extent, float(mesh.extents.min()))
    if mesh.is_watertight and not float(mesh.volume) > 0:
        raise ValueError(
            f"object mesh {path} encloses a volume of {float(mesh.volume):.3g} m³: its faces point inwards "
            "(trimesh's fix_normals() turns them) or it is flat"
        )
    mesh.apply_translation(-mesh.bounds.mean(0))
    mass = params.get("mass")
    if mass is None:
        if not mesh.is_watertight:
            raise ValueError(
                f"object mesh {path} is not watertight, so its volume (for a mass from the density) is undefined: "
                f"give its mass ({mesh_object(path, scale=scale, mass=0.1)})"
            )
        mass = params.get("density", DEFAULT_DENSITY) * abs(float(mesh.volume))
    if not (mass > 0 and math.isfinite(mass)):
        raise ValueError(f"object '{name}': mass must be > 0, got {mass}")
    parts = _convex_parts(mesh, path, scale)
    return {
        "family": "mesh",
        "scale": scale,
        "mass": float(mass),
        "friction": params.get("friction", 0.8),
        "longest_side": extent,
        "parts": [{"type": "mesh", "file": str(p.resolve()), "pos": [0.0, 0.0, 0.0]} for p in parts],
        "tasks": ["in_hand", "arm_hand"],
    }
