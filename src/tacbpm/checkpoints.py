"""The checkpoint format's one home: kinds, header, integrity, the newest readable checkpoint of a run, slimming.

Every tacbpm checkpoint is a ``torch.save`` dict of a kind (:data:`CHECKPOINT_KEYS`): a PPO policy (a teacher,
a downstream policy, a zoo entry), eight batched teachers, a distillation run's state or a prior bundle.
:func:`read_checkpoint` is the only reader: it checks the archive's CRCs before unpickling, that every tensor
is finite and (with ``kinds``) the header, so bit rot, a diverged run and a foreign file are named errors,
and a run folder's fallback to its previous checkpoint (:func:`newest_readable_checkpoint`) covers them as it
covers a save cut short. Writing is :func:`tacbpm.files.atomic_save`; :func:`split_checkpoint` splits eight
batched teachers into one rsl_rl PPO checkpoint each (:func:`teacher_state`: the batched state-dict layout of
:mod:`tacbpm.algorithms.batched_ppo` read without building the networks).
"""

from __future__ import annotations

import os
import pickle
import re
import zipfile
from pathlib import Path

import torch

CHECKPOINTS = "model_*.pt"
"""A run's checkpoints, ``model_<iteration>.pt`` (:func:`run_checkpoints` orders them; :mod:`tacbpm.runs` the rest)."""


def _archive_problem(path: Path) -> str | None:
    """Why ``path`` is not an intact ``torch.save`` archive (a member failing its CRC: bit rot), or ``None``."""
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except zipfile.BadZipFile as err:
        return f"not a complete archive (truncated or not a checkpoint?): {err}"
    except (OSError, RuntimeError, ValueError, EOFError) as err:  # an unreadable or damaged member header
        return f"damaged archive: {str(err).splitlines()[0] if str(err) else type(err).__name__}"
    if bad is not None:
        return f"member {bad} fails its CRC check (bit rot or a damaged copy)"
    return None


def non_finite_tensors(payload: object, prefix: str = "") -> list[str]:
    """Dotted keys of the floating-point tensors in ``payload`` (nested dicts/lists) holding NaN or inf."""
    found = []
    if isinstance(payload, torch.Tensor):
        if payload.is_floating_point() and not bool(torch.isfinite(payload).all()):
            found.append(f"{prefix} ({int((~torch.isfinite(payload)).sum())} of {payload.numel()} values)")
    elif isinstance(payload, dict):
        for key, value in payload.items():
            found += non_finite_tensors(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(payload, (list, tuple)):
        for k, value in enumerate(payload):
            found += non_finite_tensors(value, f"{prefix}[{k}]")
    return found


BUNDLE_FORMAT = "tacbpm.prior_bundle/1"
"""``format`` of a prior bundle (``prior.pt``, :meth:`tacbpm.models.latent_controller.LatentController.save_bundle`)."""

CHECKPOINT_KEYS = {
    "ppo": ("iter", "config", "signature", "obs_groups", "actor_cfg", "actor_state_dict"),
    "multi_teacher": ("iter", "config", "signature", "teachers", "batched"),
    "distillation": ("iter", "config", "signature"),
    "prior_bundle": ("state_dict", "latent_cfg", "dims", "meta"),
}
"""What each kind of tacbpm checkpoint holds at least: a PPO policy (a teacher, a downstream policy, a zoo
entry), eight batched teachers, a distillation run's state, a prior bundle."""


def checkpoint_kind(payload: dict, path: str | Path = "checkpoint") -> str:
    """The kind of a loaded checkpoint (a key of :data:`CHECKPOINT_KEYS`), its header checked.

    Raises:
        ValueError: If ``payload`` is no tacbpm checkpoint, or one that lacks what its kind holds.
    """
    kind = "prior_bundle" if payload.get("format") == BUNDLE_FORMAT else payload.get("kind")
    if kind not in CHECKPOINT_KEYS:
        keys = ", ".join(sorted(map(str, payload))[:6]) or "none"
        raise ValueError(
            f"{path} is not a tacbpm checkpoint (no known kind; its keys: {keys}); give a run's model_<it>.pt, "
            "a teacher_<object>.pt or a prior.pt"
        )
    missing = [key for key in CHECKPOINT_KEYS[kind] if key not in payload]
    if missing:
        raise ValueError(f"{path} is an incomplete tacbpm {kind} checkpoint: it has no {', '.join(missing)}")
    return kind


def read_checkpoint(
    path: str | Path,
    map_location: str = "cpu",
    *,
    kinds: tuple[str, ...] | None = None,
    base_dir: str | Path | None = None,
) -> dict:
    """Load a tacbpm checkpoint or bundle, checked: intact archive, a dict, finite tensors.

    The archive's CRCs are checked before it is unpickled (``torch.load`` itself reads a flipped byte of a
    weight as a different weight), and every floating-point tensor must be finite (a diverged run's
    checkpoint is refused rather than evaluated, exported or resumed from). So a run folder's fallback to its
    previous checkpoint (:func:`newest_readable_checkpoint`) covers bit rot and
    divergence as it covers a save cut short. A zoo policy stored over its prior bundle (``base``,
    :func:`slim_policy`) comes back whole: :func:`restore_base` reads the bundle (from ``base_dir``, default the
    file's folder).

    Raises:
        FileNotFoundError: If there is no such file (or no such base bundle).
        ValueError: If the file is truncated, corrupt, not a checkpoint (a dict) or holds non-finite values; with
            ``kinds``, also if it is not a complete checkpoint of one of those kinds (:func:`checkpoint_kind`).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    problem = _archive_problem(path)
    if problem is not None:
        raise ValueError(f"{path} is not a readable checkpoint: {problem}")
    try:
        payload = torch.load(path, weights_only=False, map_location=map_location)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError, OSError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{path} is not a readable checkpoint (truncated or corrupt?): {reason}") from None
    if not isinstance(payload, dict):
        raise ValueError(f"{path} is not a tacbpm checkpoint (it holds a {type(payload).__name__})")
    if kinds is not None:
        kind = checkpoint_kind(payload, path)
        if kind not in kinds:
            raise ValueError(f"{path} is a tacbpm {kind} checkpoint; this needs a {' or '.join(kinds)} checkpoint")
    bad = non_finite_tensors(payload)
    if bad:
        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
        raise ValueError(f"{path} holds non-finite values in {bad[0]}{more} (a diverged run?)")
    for holder in ("actor_state_dict", "state_dict"):  # a zoo file's int8 layers, as float32
        if isinstance(payload.get(holder), dict):
            payload[holder] = unpack_layers(payload[holder])
    if isinstance(payload.get("base"), dict) and isinstance(payload.get("actor_state_dict"), dict):
        payload = restore_base(payload, path, map_location, base_dir)
    return payload


CHECKPOINT_RE = re.compile(r"model_(\d+)\.pt$")


def run_checkpoints(run_dir: str | Path) -> list[tuple[int, Path]]:
    """Every ``model_<it>.pt`` of a run folder with its iteration, oldest first."""
    found = ((int(m.group(1)), p) for p in Path(run_dir).glob(CHECKPOINTS) if (m := CHECKPOINT_RE.search(p.name)))
    return sorted(found)


def latest_checkpoint(run_dir: str | Path) -> Path:
    """The ``model_<it>.pt`` with the highest iteration in a run folder.

    Raises:
        FileNotFoundError: If the folder holds no checkpoint.
    """
    found = run_checkpoints(run_dir)
    if not found:
        raise FileNotFoundError(f"no checkpoint (model_<iteration>.pt) in {run_dir}")
    return found[-1][1]


def newest_readable_checkpoint(run_dir: str | Path) -> tuple[Path, dict, list[str]]:
    """The newest ``model_<it>.pt`` of a run folder that loads, its payload, and why each newer one was skipped.

    Raises:
        FileNotFoundError: If the folder holds no checkpoint.
        ValueError: If none of them can be read.
    """
    found = run_checkpoints(run_dir)[::-1]  # newest first
    if not found:
        raise FileNotFoundError(f"no checkpoint (model_<iteration>.pt) in {run_dir}")
    skipped = []
    for _, path in found:
        try:
            payload = read_checkpoint(path)
        except ValueError as err:
            skipped.append(str(err))
            continue
        return path, payload, skipped
    raise ValueError(f"no readable checkpoint in {run_dir}: " + "; ".join(skipped))


SLIM_KEYS = (
    "kind",
    "teacher",
    "iter",
    "env_steps",
    "config",
    "signature",
    "obs_groups",
    "actor_cfg",
    "env_state",
    "card",
)
"""What a slim policy (a zoo entry) keeps of a PPO checkpoint besides the actor's weights."""


INT8_SCALE = ".int8_scale"
"""Suffix of the float32 per-row scale stored beside a layer weight kept as int8 (:func:`pack_layers`)."""


def pack_layers(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``state`` as a zoo file stores it: layer weights in int8, biases in float16, the rest as it is.

    Each layer weight (``*.weight``, 2-D or more) is int8 with a float32 scale per output row (``<key>.int8_scale``,
    the row's largest magnitude over 127); normalizer statistics, log-stds and buffers stay as they are.
    :func:`unpack_layers` (which :func:`read_checkpoint` applies) gives float32 weights back, each within half a
    scale step of the original.
    """
    out = {}
    for k, v in state.items():
        if not (isinstance(v, torch.Tensor) and v.is_floating_point() and k.endswith((".weight", ".bias"))):
            out[k] = v
        elif k.endswith(".weight") and v.dim() >= 2:
            rows = v.detach().float().reshape(v.shape[0], -1)
            scale = rows.abs().amax(dim=1).clamp_min(1e-30) / 127.0
            out[k] = torch.round(rows / scale[:, None]).clamp(-127, 127).to(torch.int8).reshape(v.shape)
            out[k + INT8_SCALE] = scale
        else:  # float16 where it holds the value (a bias past 65504 would become inf)
            out[k] = v.half() if bool(v.abs().max() < 65504) else v
    return out


def unpack_layers(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A :func:`pack_layers` state as float32 again: int8 weights times their scales, float16 biases widened.

    A state without int8 weights is returned as it is (a float16 zoo file from before packing loads as it did).

    Raises:
        ValueError: If an int8 layer weight has no scale (it would load as raw integers).
    """
    packed = [k for k, v in state.items() if isinstance(v, torch.Tensor) and v.dtype == torch.int8]
    unscaled = [k for k in packed if k + INT8_SCALE not in state]
    if unscaled:
        raise ValueError(f"int8 layer weights without their {INT8_SCALE}: {unscaled[:3]}")
    if not packed:
        return state
    out = {}
    for k, v in state.items():
        if k.endswith(INT8_SCALE):
            continue
        if k in packed:
            out[k] = v.float() * state[k + INT8_SCALE].view(-1, *([1] * (v.dim() - 1)))
        elif isinstance(v, torch.Tensor) and v.dtype == torch.float16:
            out[k] = v.float()
        else:
            out[k] = v
    return out


def slim_policy(payload: dict, *, source: str | Path = "checkpoint", base: tuple[dict, dict] | None = None) -> dict:
    """The actor of a PPO checkpoint, its layers packed (:func:`pack_layers`; normalizers as they are): a zoo entry.

    With ``base`` (a prior bundle as :func:`read_checkpoint` gives it, and its reference ``{"file": path from the
    slim file's folder, "sha256": ...}``), the actor's modules that equal the bundle's, every tensor of them (the
    frozen normalizer and prior, and a frozen decoder; under the actor's key or that key less its module's prefix,
    ``controller.``) are not stored: the file names the bundle (``base``: file, SHA-256, actor key -> bundle key) and
    :func:`read_checkpoint` restores them from it. A downstream policy so stores only what it learned.

    Raises:
        ValueError: If ``payload`` (read from ``source``) is not a single-policy PPO checkpoint, or ``base`` is
            no prior bundle.
    """
    if payload.get("kind") != "ppo" or not isinstance(payload.get("actor_state_dict"), dict):
        raise ValueError(f"{source}: not a single-policy PPO checkpoint (kind {payload.get('kind')!r})")
    actor, ref = dict(payload["actor_state_dict"]), None
    if base is not None:
        bundle, ref = base
        if checkpoint_kind(bundle, ref.get("file", "base")) != "prior_bundle":
            raise ValueError(f"{ref.get('file')}: a policy's base must be a prior bundle")
        state = bundle["state_dict"]
        pairs = {}  # the actor's key -> the bundle's: the same, or the actor's less its prefix (``controller.``)
        for k in actor:
            name = next((n for n in (k, k.partition(".")[2]) if n in state), None)
            if name is not None:
                pairs[k] = name
        modules: dict[str, list[str]] = {}
        for k, name in pairs.items():
            modules.setdefault(name.split(".")[0], []).append(k)
        same = {  # whole modules only (a zero bias alone would tie the file to a bundle it does not need)
            k: pairs[k]
            for keys in modules.values()
            if all(_equal(actor[k], state[pairs[k]]) for k in keys)
            for k in keys
        }
        ref = {"file": str(ref["file"]), "sha256": str(ref["sha256"]), "keys": same} if same else None
        actor = {k: v for k, v in actor.items() if k not in same}  # nothing shared: stored whole, naming no base
    slim = {**{k: payload[k] for k in SLIM_KEYS if k in payload}, "actor_state_dict": pack_layers(actor)}
    return {**slim, "zoo": True, **({"base": ref} if ref else {})}


def slim_bundle(payload: dict, *, source: str | Path = "bundle") -> dict:
    """A prior bundle with its layers packed (:func:`pack_layers`; normalizers as they are): the zoo's prior file.

    Raises:
        ValueError: If ``payload`` (read from ``source``) is not a prior bundle.
    """
    if checkpoint_kind(payload, source) != "prior_bundle":
        raise ValueError(f"{source}: not a prior bundle")
    return {**payload, "state_dict": pack_layers(payload["state_dict"])}


def _equal(a: torch.Tensor, b: torch.Tensor) -> bool:
    return a.shape == b.shape and a.dtype.is_floating_point == b.dtype.is_floating_point and torch.equal(a, b.to(a))


def restore_base(payload: dict, path: Path, map_location: str = "cpu", base_dir: str | Path | None = None) -> dict:
    """A slim policy stored over a prior bundle (:func:`slim_policy`'s ``base``) with the bundle's tensors back.

    The bundle is looked for at the reference's path from ``base_dir`` (default: the policy's own folder, so
    ``zoo/downstream/<name>.pt`` finds ``../priors/<prior>.pt``) and must have the recorded SHA-256.

    Raises:
        FileNotFoundError: If the bundle is not there.
        ValueError: If it is another file, or lacks a tensor the policy needs.
    """
    from tacbpm.files import file_sha256

    ref = payload["base"]
    where = Path(os.path.normpath(Path(base_dir if base_dir is not None else path.parent) / ref["file"]))
    named = f"prior bundle {ref['file']} (sha256 {ref['sha256'][:12]}…)"
    if not where.is_file():
        raise FileNotFoundError(
            f"{path} stores only what it learned over the {named}, which is not at {where}: keep the policy "
            "where its prior is found (the zoo's layout: downstream/ beside priors/)"
        )
    if file_sha256(where) != ref["sha256"]:
        raise ValueError(f"{path} was trained over the {named}; {where} is another file")
    state = read_checkpoint(where, map_location, kinds=("prior_bundle",))["state_dict"]
    keys = ref["keys"]
    missing = [name for name in keys.values() if name not in state]
    if missing:
        raise ValueError(f"{path}: its {named} lacks {missing[:3]}")
    actor = {**{k: state[name] for k, name in keys.items()}, **payload["actor_state_dict"]}
    return {**payload, "actor_state_dict": actor}


def without_optimizer(payload: dict) -> dict:
    """``payload`` without its optimizer state (a finished run's checkpoint for evaluation: about a third)."""
    out = {k: v for k, v in payload.items() if k != "optimizer_state_dict"}
    if isinstance(out.get("batched"), dict):  # an eight-teacher run's Adam state
        out["batched"] = {k: v for k, v in out["batched"].items() if k != "optimizer"}
    return out


def _mlp_state(state: dict[str, torch.Tensor], name: str, t: int, k: int) -> dict[str, torch.Tensor]:
    """Teacher ``t`` of the stacked MLP ``name`` in a batched state dict, as an rsl_rl ``MLP`` state dict."""
    num_layers = sum(key.startswith(f"{name}.weights.") for key in state) // k
    out = {}
    for i in range(num_layers):
        out[f"mlp.{2 * i}.weight"] = state[f"{name}.weights.{t * num_layers + i}"].detach().clone()
        out[f"mlp.{2 * i}.bias"] = state[f"{name}.biases.{t * num_layers + i}"].detach().clone()
    return out


def teacher_state(state: dict[str, torch.Tensor], t: int, k: int) -> tuple[dict, dict]:
    """Teacher ``t`` of a state dict of ``k`` batched teachers (``BatchedActorCritic``) as rsl_rl state dicts.

    Returns (actor, critic) in rsl_rl's ``MLPModel`` layout: a saved run checkpoint's teachers, read without
    building the environment.
    """
    actor, critic = _mlp_state(state, "actor", t, k), _mlp_state(state, "critic", t, k)
    actor["distribution.log_std_param"] = state[f"log_std.{t}"].detach().clone()
    for out, norm in ((actor, "actor_norm"), (critic, "critic_norm")):
        out["obs_normalizer._mean"] = state[f"{norm}.mean"][t].clone()
        out["obs_normalizer._var"] = state[f"{norm}.var"][t].clone()
        out["obs_normalizer._std"] = state[f"{norm}.std"][t].clone()
        out["obs_normalizer.count"] = state[f"{norm}.count"][t, 0, 0].clone()
    return actor, critic


def teacher_optimizer_state(full: dict, t: int) -> dict:
    """Teacher ``t``'s part of a batched PPO optimizer state dict as an rsl_rl ``PPO`` optimizer's.

    One Adam group per teacher becomes one group in rsl_rl's parameter order, with a float learning rate and
    rsl_rl's own Adam implementation (not the fused one).
    """
    group = full["param_groups"][t]
    ids = group["params"]
    plain = {key: float(v) if key == "lr" else v for key, v in group.items() if key not in ("fused", "params")}

    def unfused(state: dict) -> dict:  # rsl_rl's (unfused) Adam keeps its step counts on the CPU
        return {key: v.cpu() if key == "step" else v for key, v in state.items()}

    return {
        "state": {i: unfused(full["state"][pid]) for i, pid in enumerate(ids) if pid in full["state"]},
        "param_groups": [{**plain, "params": list(range(len(ids)))}],
    }


def split_checkpoint(payload: dict, *, optimizer: bool = True) -> dict[str, dict]:
    """A multi-teacher run checkpoint (``model_<it>.pt``) as one rsl_rl PPO checkpoint per teacher.

    These are the ``teacher_<object>.pt`` files every save writes; from an older ``model_<it>.pt`` they give
    that iteration's teachers (``tools/zoo.py teachers``). ``optimizer=False`` leaves out the Adam state; the
    RNG streams stay with the run checkpoint.

    Raises:
        ValueError: If ``payload`` is not a batched multi-teacher checkpoint.
    """
    if payload.get("kind") != "multi_teacher" or "batched" not in payload:
        raise ValueError(f"not a batched multi-teacher checkpoint (kind {payload.get('kind')!r})")
    common = {key: v for key, v in payload.items() if key not in ("kind", "teachers", "batched", "rng")}
    names, batched = list(payload["teachers"]), payload["batched"]
    out = {}
    for t, name in enumerate(names):
        actor, critic = teacher_state(batched["model"], t, len(names))
        out[name] = dict(common, actor_state_dict=actor, critic_state_dict=critic, kind="ppo", teacher=name)
        if optimizer:
            out[name]["optimizer_state_dict"] = teacher_optimizer_state(batched["optimizer"], t)
    return out
