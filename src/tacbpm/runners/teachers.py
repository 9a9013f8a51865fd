"""Loading trained PPO policies (teachers) as frozen deterministic actors."""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from tacbpm.checkpoints import latest_checkpoint, read_checkpoint, run_checkpoints
from tacbpm.models.model_cfg import build_model
from tacbpm.runners.checkpoint import check_signature


def find_teacher_checkpoints(spec: str) -> list[tuple[str, Path]]:
    """Teacher checkpoints named by ``spec``: comma-separated run folders or ``.pt`` files.

    A folder of an eight-teacher run contributes its ``teacher_<object>.pt`` files, which must be of one
    iteration (a set a killed save left mixed is refused); a single-teacher run folder its latest
    ``model_<it>.pt``. Returns (object name, path) pairs in the given order.

    Raises:
        FileNotFoundError: If a path does not exist or holds no checkpoint.
        ValueError: If a run folder's teacher files are of different iterations.
    """
    found: list[tuple[str, Path]] = []
    for item in (s.strip() for s in spec.split(",") if s.strip()):
        path = Path(item)
        if path.is_dir() and (files := sorted(path.glob("teacher_*.pt"))):
            payloads = {p: read_checkpoint(p, kinds=("ppo",)) for p in files}  # each file read once
            check_one_iteration(payloads, path)
        elif path.is_dir() or path.is_file():
            ckpt = latest_checkpoint(path) if path.is_dir() else path
            payloads = {ckpt: read_checkpoint(ckpt, kinds=("ppo", "multi_teacher"))}
        else:
            raise FileNotFoundError(f"teacher checkpoint or run folder not found: {path}")
        found += [(_object_of(payload, p), p) for p, payload in payloads.items()]
    return found


def check_one_iteration(payloads: dict[Path, dict], folder: Path) -> None:
    """The teacher files of a run folder (``payloads``: each file's checkpoint) are of one iteration.

    A run's saves write them as a set.

    Only a run's folder (a ``config.yaml`` or a ``model_<it>.pt`` beside the files) is checked: a folder gathered
    from several runs (``zoo/teachers_spheres``: each pair of scales trained by its own unit) holds teachers of
    different iterations by design.

    Raises:
        ValueError: If a run's teacher files are not of one iteration, naming each one's and how to make a set.
    """
    if not ((folder / "config.yaml").is_file() or run_checkpoints(folder)):
        return
    iters = {p.name: int(payload.get("iter", -1)) for p, payload in payloads.items()}
    if len(set(iters.values())) > 1:
        newest = max(iters.values())
        each = ", ".join(f"{name} {it}" for name, it in iters.items())
        raise ValueError(
            f"{folder}: its teacher files are of different iterations ({each}): a save was cut short. Make one set "
            f"from one checkpoint (python tools/zoo.py teachers {folder}/model_{newest}.pt <folder>) and distil that"
        )


def teacher_object(path: Path) -> str:
    """The object a teacher checkpoint was trained on.

    Raises:
        ValueError: If ``path`` is no PPO (or eight-teacher) checkpoint, or one of several objects.
    """
    return _object_of(read_checkpoint(path, kinds=("ppo", "multi_teacher")), path)


def _object_of(payload: dict, path: Path) -> str:
    """:func:`teacher_object` of a checkpoint already read (``payload``, from ``path``)."""
    if "teacher" in payload:
        return payload["teacher"]
    objects = payload["config"]["env"]["scene"]["objects"]
    if len(set(objects)) != 1:
        raise ValueError(f"{path} was trained on several objects {objects}; pass its teacher_<object>.pt files")
    return objects[0]


class FrozenActor(torch.nn.Module):
    """A PPO actor restored from its checkpoint, returning the deterministic (mean) action in [-1, 1]."""

    def __init__(self, path: str | Path, obs: TensorDict, signature: dict, device: str) -> None:
        """Rebuild the actor network of checkpoint ``path`` for observations shaped like ``obs``.

        Raises:
            ValueError: If the checkpoint does not fit the environment (task, actions, observation sizes).
        """
        super().__init__()
        payload = read_checkpoint(path, map_location=device)
        if payload.get("kind") != "ppo":
            raise ValueError(f"{path} is not a PPO policy checkpoint")
        groups = {"actor": list(payload["obs_groups"]["actor"])}
        check_signature(payload["signature"], signature, groups=groups["actor"], path=str(path))
        self.actor = build_model(payload["actor_cfg"], obs, groups, "actor", signature["num_actions"], device)
        self.actor.load_state_dict(payload["actor_state_dict"])
        self.actor.eval()
        self.actor.requires_grad_(False)
        self.obs_groups = groups["actor"]
        self.path = Path(path)

    @torch.no_grad()
    def forward(self, obs: TensorDict) -> torch.Tensor:
        """Deterministic normalized joint targets, clipped to the action range."""
        return self.actor(obs).clamp(-1.0, 1.0)
