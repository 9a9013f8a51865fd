"""One ONNX graph from raw frame history to joint position targets.

Inputs (batch 1, history H oldest first, J joints, P = 5 pads, thumb first):

==================  ==============  ===========================================================
``joint_pos``       (1, H, J) rad   measured joint positions
``prev_targets``    (1, H, J) rad   servo targets sent at those frames
``pad_force``       (1, H, P) N     processed (smoothed, thresholded) pad forces
``pad_position``    (1, H, P, 3) m  processed contact points in each pad's frame
``goal``            (1, G)          the task input (relative goal rotation xyzw, or axis command); absent
                                    from a prior bundle's graph (the prior mean reads no goal)
``taxels``          (1, P, R, C, 3) the current taxel grids [N per taxel]: pressure, shear along the rows and
                                    along the columns (only graphs of policies on a taxel prior)
==================  ==============  ===========================================================

Output ``target`` (1, J) rad: the next servo targets, and ``action`` (1, J) the normalized action. Fused
inside: the joint-limit normalization, the policy's state normalizer, the prior mean, the residual policy
mean and the decoder (residual-latent variants) or the MLP, and the action term (scaling to the joint
limits and the EMA with the last target). The tactile processing is the runtime's (it needs state across
steps the graph does not keep); the grids are read as the simulation reports them (gain, noise and the
pad's dead-band applied, not smoothed).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
import torch.nn as nn

from tacbpm.checkpoints import BUNDLE_FORMAT, read_checkpoint
from tacbpm.models.latent_controller import LatentController
from tacbpm.models.model_cfg import build_model

DEPLOYABLE_GROUPS = {"student", "student_taxels", "goal"}


class ExportedPolicy(nn.Module):
    """Raw frames -> normalized student state -> deterministic policy -> action term (see the module docstring)."""

    def __init__(
        self,
        policy: nn.Module,
        *,
        mode: str,
        lower: torch.Tensor,
        upper: torch.Tensor,
        ema: float,
        latent_dim: int = 0,
        zero_privileged: int = 0,
        taxel_grid: tuple[int, int, int] | None = None,
    ) -> None:
        super().__init__()
        self.policy, self.mode, self.latent_dim, self.zero_privileged = policy, mode, latent_dim, zero_privileged
        self.taxel_grid = tuple(taxel_grid) if taxel_grid else None
        """(pads, rows, cols) of the ``taxels`` input; ``None``: the graph has none."""
        self.register_buffer("lower", lower.float())
        self.register_buffer("upper", upper.float())
        self.ema = float(ema)

    def normalize(self, q: torch.Tensor) -> torch.Tensor:
        """Joint values [rad] -> [-1, 1] over the limits (the environment's normalization)."""
        return 2.0 * (q - self.lower) / (self.upper - self.lower) - 1.0

    def forward(
        self,
        joint_pos: torch.Tensor,
        prev_targets: torch.Tensor,
        pad_force: torch.Tensor,
        pad_position: torch.Tensor,
        goal: torch.Tensor,
        taxels: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Next targets [rad] and the normalized action."""
        b = joint_pos.shape[0]
        student = torch.cat(
            (
                self.normalize(joint_pos).reshape(b, -1),
                self.normalize(prev_targets).reshape(b, -1),
                pad_force.reshape(b, -1),
                pad_position.reshape(b, -1),
            ),
            dim=-1,
        )
        obs = {"student": student, "goal": goal}
        if self.taxel_grid is not None:
            obs["student_taxels"] = taxels.reshape(b, -1)
        if self.mode == "prior":
            action = self.policy.act_prior(self.policy.state_of(obs))
        else:
            if self.zero_privileged:
                obs["privileged"] = torch.zeros(b, self.zero_privileged, dtype=student.dtype, device=student.device)
            action = self.policy(obs)[..., self.latent_dim :]
        action = action.clamp(-1.0, 1.0)
        target = self.lower + 0.5 * (action + 1.0) * (self.upper - self.lower)
        target = self.ema * target + (1.0 - self.ema) * prev_targets[:, -1]
        return target, action


def build_exported(
    checkpoint: str | Path,
    example_obs: dict,
    signature: dict,
    *,
    lower: torch.Tensor,
    upper: torch.Tensor,
    ema: float,
    taxel_grid: tuple[int, int, int] | None = None,
) -> ExportedPolicy:
    """An :class:`ExportedPolicy` for a policy checkpoint or a prior bundle (prior mode).

    ``taxel_grid`` is the environment's (pads, rows, cols); the graph gets a ``taxels`` input when the policy
    reads the grids.

    Raises:
        ValueError: For teachers (they read privileged simulator state), other non-deployable checkpoints, and
            weights or normalizer statistics with NaN or inf (a diverged run: the graph would send NaN targets;
            :func:`tacbpm.checkpoints.read_checkpoint` refuses them).
    """
    payload = read_checkpoint(checkpoint)
    if payload.get("format") == BUNDLE_FORMAT:
        controller, _ = LatentController.load_bundle(checkpoint)
        grid = controller.dims["taxels"]
        return ExportedPolicy(controller.eval(), mode="prior", lower=lower, upper=upper, ema=ema, taxel_grid=grid)
    if payload.get("kind") != "ppo":
        raise ValueError(f"{checkpoint} is not a policy checkpoint or a prior bundle")
    variant = payload.get("config", {}).get("variant")
    groups = list(payload["obs_groups"]["actor"])
    if variant != "pretrained-actor" and not set(groups) <= DEPLOYABLE_GROUPS:
        raise ValueError(
            f"{checkpoint} reads {groups}: teachers use privileged simulator state and cannot run on "
            "the real hand; export a downstream policy (student + goal)"
        )
    num_actions = payload["signature"]["num_actions"]
    latent = num_actions - signature["num_actions"]
    actor = build_model(payload["actor_cfg"], example_obs, {"actor": groups}, "actor", num_actions, "cpu")
    actor.load_state_dict(payload["actor_state_dict"])
    privileged = example_obs["privileged"].shape[-1] if variant == "pretrained-actor" else 0
    grid = taxel_grid if "student_taxels" in groups else None
    return ExportedPolicy(
        actor.eval(),
        mode="actor",
        lower=lower,
        upper=upper,
        ema=ema,
        latent_dim=latent,
        zero_privileged=privileged,
        taxel_grid=grid,
    )


def export_onnx(
    module: ExportedPolicy,
    path: str | Path,
    *,
    history: int,
    num_joints: int,
    num_pads: int,
    goal_dim: int,
    metadata: dict,
) -> Path:
    """Write the ONNX graph (opset 18) with ``metadata`` (JSON) in its metadata properties.

    The inputs are the module docstring's; ``taxels`` only when ``module`` reads the grids. The graph is
    traced into a temporary file and swapped into place whole (:func:`tacbpm.files.atomic_write`): a full
    disk leaves the previous ``path`` (or none), never a truncated graph.

    Raises:
        WriteError: If the graph cannot be written (the path, and a full disk named as such).
    """
    import onnx

    from tacbpm.files import WriteError, atomic_write, write_failure

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    inputs = (
        torch.zeros(1, history, num_joints, device="cpu"),
        torch.zeros(1, history, num_joints, device="cpu"),
        torch.zeros(1, history, num_pads, device="cpu"),
        torch.zeros(1, history, num_pads, 3, device="cpu"),
        torch.zeros(1, goal_dim, device="cpu"),
    )
    names = ["joint_pos", "prev_targets", "pad_force", "pad_position", "goal"]
    if module.taxel_grid is not None:
        inputs += (torch.zeros(1, *module.taxel_grid, 3, device="cpu"),)
        names.append("taxels")
    traced = path.with_name(path.name + ".trace.tmp")
    try:
        torch.onnx.export(
            module,
            inputs,
            str(traced),
            input_names=names,
            output_names=["target", "action"],
            opset_version=18,
            dynamo=False,
            dynamic_axes={n: {0: "batch"} for n in (*names, "target", "action")},
        )
        model = onnx.load(str(traced))
    except OSError as err:  # the trace's own write: a full disk, permissions
        raise WriteError(f"could not write {path}: {write_failure(err, path.parent)}") from err
    finally:
        traced.unlink(missing_ok=True)
    entry = model.metadata_props.add()
    entry.key, entry.value = "tacbpm", json.dumps(metadata)
    return atomic_write(path, model.SerializeToString())


def read_metadata(path: str | Path) -> dict:
    """The tacbpm metadata of an exported graph (joint order, limits, rates, tactile settings)."""
    import onnx

    for entry in onnx.load(str(path)).metadata_props:
        if entry.key == "tacbpm":
            return json.loads(entry.value)
    raise ValueError(f"{path} has no tacbpm metadata (not written by tacbpm-export)")
