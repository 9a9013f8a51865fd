"""Downstream methods and baselines as configurations of one PPO runner (not forks).

========================  ======================================================================
variant                   policy
========================  ======================================================================
``main``                  residual latent Δz on the tactile prior, decoder finetuned (TacBPM)
``frozen-decoder``        the same with the decoder frozen (strict reuse)
``no-tactile``            residual latent on the no-tactile prior (tactile zeroed before normalization, and
                          in the critic's input)
``single-scale``          residual latent on a prior distilled from one sphere teacher
``action-residual``       joint-space residual on the prior's decoded action
``pretrained-actor``      a sphere teacher's actor finetuned; its privileged inputs are zeroed
``scratch``               PPO without the prior, with the teachers' action head (previous target + MLP)
``scratch-plain``         PPO on raw absolute targets (an MLP whose zero output opens the grasp)
========================  ======================================================================

All read ``student`` + ``goal`` only (on a taxel prior the prior's variants also ``student_taxels``, the grids
it was distilled with, which ``tacbpm-train`` turns on) and share the reward, curriculum, env count and
PPO settings.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tacbpm.checkpoints import read_checkpoint
from tacbpm.config import VARIANTS, AgentCfg, ppo_train_dict
from tacbpm.models.action_residual_actor import ActionResidualActor
from tacbpm.models.latent_controller import LatentController, check_bundle_fits
from tacbpm.models.residual_latent_actor import LatentActionEnv, ResidualLatentActor
from tacbpm.runners.checkpoint import check_signature, env_signature
from tacbpm.runners.layout import tactile_slices
from tacbpm.wrappers import EnvWrapper

LATENT_VARIANTS = ("main", "frozen-decoder", "no-tactile", "single-scale")


class ZeroChannelsEnv(EnvWrapper):
    """Observations with some channels zeroed: whole groups, or (start, stop) slices of a group."""

    def __init__(self, env: VecEnv, channels: dict[str, list[tuple[int, int]] | None]) -> None:
        """Wrap ``env``.

        Args:
            env: The environment.
            channels: Group -> slices to zero (``None``: the whole group).
        """
        super().__init__(env)
        self.channels = channels

    def _zero(self, obs: TensorDict) -> TensorDict:
        obs = obs.clone(recurse=False)
        for group, slices in self.channels.items():
            if slices is None:
                obs[group] = torch.zeros_like(obs[group])
                continue
            x = obs[group].clone()
            for start, stop in slices:
                x[..., start:stop] = 0.0
            obs[group] = x
        return obs

    def get_observations(self) -> TensorDict:
        """Observations with the channels zeroed."""
        return self._zero(self.env.get_observations())

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step and zero the channels."""
        obs, rew, done, extras = self.env.step(actions)
        return self._zero(obs), rew, done, extras


def critic_tactile_slices(env: VecEnv) -> list[tuple[int, int]]:
    """The tactile channels of the critic's input, which begins with the student state (checked here).

    Raises:
        ValueError: If the critic group does not start with the student state.
    """
    obs = env.get_observations()
    d = obs["student"].shape[-1]
    if obs["critic"].shape[-1] < d or not torch.equal(obs["critic"][..., :d], obs["student"]):
        raise ValueError("the no-tactile variant needs a critic group that begins with the student state")
    return tactile_slices(env)


PRIOR_VARIANTS = (*LATENT_VARIANTS, "action-residual")


def prior_groups(bundle: dict) -> tuple[str, ...]:
    """The observation groups a prior bundle's controller reads (``student``, and ``student_taxels``).

    Args:
        bundle: The bundle file's contents (``read_checkpoint``).
    """
    return ("student", "student_taxels") if bundle.get("dims", {}).get("taxels") else ("student",)


def load_prior(path: str, env: VecEnv, variant: str, device: str) -> LatentController:
    """Load a prior bundle and check that it fits ``env`` and ``variant``.

    Raises:
        ValueError: For a bundle of another robot/dimensions, or of the wrong kind for the variant.
    """
    controller, meta = LatentController.load_bundle(path, map_location=device)
    check_bundle_fits(meta, env_signature(env), path=str(path), groups=tuple(controller.obs_groups))
    if variant == "no-tactile" and not meta.get("no_tactile"):
        raise ValueError(f"--variant no-tactile needs a prior distilled with --no-tactile; {path} has tactile input")
    if variant in ("main", "frozen-decoder", "single-scale") and meta.get("no_tactile"):
        raise ValueError(f"--variant {variant} needs a tactile prior; {path} was distilled with --no-tactile")
    if variant == "single-scale" and len(meta.get("teachers", {})) != 1:
        raise ValueError(f"--variant single-scale needs a prior of one teacher; {path} has {len(meta['teachers'])}")
    return controller.to(device)


def resolve_agent(
    variant: str, agent: AgentCfg, teacher: dict | None = None, prior: tuple[str, ...] = ("student",)
) -> AgentCfg:
    """The PPO settings ``variant`` trains with: ``agent`` with the variant's inputs and actor (a new object).

    Resolved once, before a run writes its ``config.yaml``, so that the saved config is what ran; resolving a
    resolved config again changes nothing (a resume rebuilds the same runner).

    Args:
        variant: One of :data:`VARIANTS`.
        agent: The parsed settings (not modified).
        teacher: For ``pretrained-actor``: the teacher checkpoint's payload (its actor inputs and shape).
        prior: For the prior's variants: the groups its controller reads (:func:`prior_groups`).

    Raises:
        ValueError: For an unknown variant, or ``pretrained-actor`` without a teacher.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant '{variant}'; choose from {', '.join(VARIANTS)}")
    if variant == "pretrained-actor":
        if teacher is None:
            raise ValueError("--variant pretrained-actor needs --pretrained <teacher checkpoint>")
        if not {"obs_groups", "actor_cfg", "actor_state_dict"} <= set(teacher):
            raise ValueError("--pretrained: not a PPO policy checkpoint (no actor); give a teacher's model_<it>.pt")
        return dataclasses.replace(
            agent,
            actor_obs=tuple(teacher["obs_groups"]["actor"]),
            actor_class="target_residual" if "offset_slice" in teacher["actor_cfg"] else "mlp",
            actor_hidden_dims=tuple(teacher["actor_cfg"]["hidden_dims"]),
        )
    groups = prior if variant in PRIOR_VARIANTS else ("student",)
    agent = dataclasses.replace(agent, actor_obs=(*groups, "goal"))
    if variant == "scratch":  # without the prior, with the teachers' action head (previous target + correction)
        return dataclasses.replace(agent, actor_class="target_residual")
    return dataclasses.replace(agent, actor_class="mlp") if variant == "scratch-plain" else agent


def build_downstream(
    variant: str,
    env: VecEnv,
    agent: AgentCfg,
    *,
    prior: str | None,
    pretrained: str | None,
    run_name: str = "",
    resolved: bool = False,
) -> tuple[VecEnv, dict, Callable[[object], None]]:
    """The environment the runner steps, its rsl_rl train dict, and a hook run after the runner is built.

    ``agent`` is used as :func:`resolve_agent` makes it for the variant (and is not modified); with
    ``resolved`` it is used as given (the CLI resolves before it saves the config, and a resumed run keeps the
    settings it was saved with).

    Raises:
        ValueError: Missing or unfitting ``--prior``/``--pretrained`` for the variant.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant '{variant}'; choose from {', '.join(VARIANTS)}")
    device = env.device
    teacher = None
    if variant == "pretrained-actor" and pretrained is not None:
        teacher = read_checkpoint(pretrained, map_location=device)
        check_signature(
            teacher["signature"], env_signature(env), groups=teacher["obs_groups"]["actor"], path=str(pretrained)
        )
    if variant == "pretrained-actor" and teacher is None:
        raise ValueError("--variant pretrained-actor needs --pretrained <teacher checkpoint>")
    if not resolved:
        groups = prior_groups(read_checkpoint(prior)) if prior is not None else ("student",)
        agent = resolve_agent(variant, agent, teacher, groups)
    if variant in PRIOR_VARIANTS:
        if prior is None:
            raise ValueError(f"--variant {variant} needs --prior <prior.pt>")
        controller = load_prior(prior, env, variant, device)
    cfg = ppo_train_dict(agent, env, run_name=run_name)
    if variant in LATENT_VARIANTS:
        cfg["actor"] = {
            "class_name": ResidualLatentActor,
            "controller": controller,
            "hidden_dims": list(agent.actor_hidden_dims),
            "activation": agent.activation,
            "init_std_ratio": agent.latent_init_std_ratio,
            "action_std": agent.latent_action_std,
            "frozen_decoder": variant == "frozen-decoder",
        }
        if variant == "no-tactile":  # the prior and the Δz head read masked states; the critic must not see it either
            env = ZeroChannelsEnv(env, {"critic": critic_tactile_slices(env)})
        return LatentActionEnv(env, controller.latent_dim), cfg, lambda runner: None
    if variant == "action-residual":
        cfg["actor"] = {
            "class_name": ActionResidualActor,
            "controller": controller,
            "hidden_dims": list(agent.actor_hidden_dims),
            "activation": agent.activation,
            "init_std": agent.init_std,
        }
        return env, cfg, lambda runner: None
    if variant in ("scratch", "scratch-plain"):
        return env, cfg, lambda runner: None

    def load_teacher(runner: object) -> None:
        runner.alg.get_policy().load_state_dict(teacher["actor_state_dict"])

    return ZeroChannelsEnv(env, {"privileged": None}), cfg, load_teacher
