"""Online multi-teacher distillation (DAgger) of specialists into the latent controller.

The student acts in the environment; at every visited state the teacher assigned to that world labels
it with its deterministic action. The loss on a rollout is

    L = ‖â − a*‖² + β(t)·KL(q(z|h,g,cue) ‖ p(z|h)) + λ·‖μ_enc,t − μ_enc,t−1‖²

with â = decoder(h, z), z ~ q by reparameterization, β annealed linearly, optional free bits per
latent dimension, and the smoothness term only between consecutive steps of the same episode.
Minibatches are sets of whole environment columns of the rollout so consecutive steps stay together.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import torch
import torch.nn as nn
from tensordict import TensorDict

from tacbpm.distributed import average_gradients, broadcast_module
from tacbpm.models.latent_controller import LatentCfg, LatentController, diag_gaussian_kl


@dataclass(kw_only=True)
class DistillCfg:
    """Distillation settings.

    The defaults are the paper's (horizon 8, Adam 3e-4, 32768-sample minibatches, five epochs);
    ``mini_batch_size`` shrinks to the batch on small CPU runs.
    """

    num_steps_per_env: int = 8
    """Rollout horizon per iteration."""
    max_iterations: int = 1000
    """Train until this many iterations in total."""
    max_env_steps: int = 0
    """Stop once this many environment steps were collected (0: no budget)."""
    save_interval: int = 50
    """Iterations between checkpoints and bundle exports."""
    max_wall_time: float = 0.0
    """Stop (and checkpoint) after this many seconds in this process (0: no limit)."""
    learning_rate: float = 3.0e-4
    """Adam learning rate (fixed)."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    mini_batch_size: int = 32768
    """Samples per minibatch (whole environment columns); capped at the batch."""
    beta_start: float = 1.0e-4
    """KL weight at iteration 0."""
    beta_end: float = 1.0e-2
    """KL weight after the annealing."""
    beta_anneal_iterations: int = 300
    """Iterations of the linear KL annealing."""
    free_bits: float = 0.0
    """Nats per latent dimension below which the KL is not penalized (0: off)."""
    smoothness: float = 0.05
    """λ of the temporal smoothness term on consecutive posterior means."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    act_with: Literal["encoder_mean", "encoder_sample"] = "encoder_mean"
    """What drives the simulation during rollouts: the decoded posterior mean, or a posterior sample."""
    no_tactile: bool = False
    """Distill the no-tactile prior: tactile channels zeroed before normalization."""
    latent: LatentCfg = field(default_factory=LatentCfg)

    def beta(self, iteration: int) -> float:
        """KL weight at ``iteration`` (linear annealing)."""
        if self.beta_anneal_iterations <= 0:
            return self.beta_end
        frac = min(1.0, iteration / self.beta_anneal_iterations)
        return self.beta_start + frac * (self.beta_end - self.beta_start)

    def validate(self, num_envs: int) -> None:
        """Reject impossible values with a message naming the field.

        Raises:
            ValueError: On the first invalid field.
        """
        checks = [
            (self.num_steps_per_env >= 2, "distill.num_steps_per_env", "must be >= 2 (the smoothness term)"),
            (self.max_iterations >= 1, "distill.max_iterations", "must be >= 1"),
            (self.learning_rate > 0, "distill.learning_rate", "must be > 0"),
            (self.num_learning_epochs >= 1, "distill.num_learning_epochs", "must be >= 1"),
            (
                self.mini_batch_size >= self.num_steps_per_env,
                "distill.mini_batch_size",
                "must hold at least one environment column (num_steps_per_env samples)",
            ),
            (self.beta_start >= 0 and self.beta_end >= 0, "distill.beta_start", "KL weights must be >= 0"),
            (self.smoothness >= 0, "distill.smoothness", "must be >= 0"),
            (self.latent.latent_dim >= 1, "distill.latent.latent_dim", "must be >= 1"),
            (num_envs >= 1, "num_envs", "must be >= 1"),
        ]
        for ok, key, why in checks:
            if not ok:
                raise ValueError(f"invalid distillation config: {key} {why}")

    def envs_per_mini_batch(self, num_envs: int) -> int:
        """Environment columns per minibatch."""
        return max(1, min(num_envs, self.mini_batch_size // self.num_steps_per_env))


class LatentDistillation:
    """Rollout storage and the update of the latent controller against teacher labels.

    rsl_rl's algorithm interface (``act``, ``process_env_step``, ``compute_returns``, ``update``, ``save``,
    ``load``), as its ``Distillation`` has it: ``teacher`` labels the states the student acts on. With
    ``partitions`` K (world ``i`` labelled by teacher ``i % K``) the update also reports each teacher's
    student-teacher action error over the rollout, ``student_teacher_action_mse`` (a (K,) tensor).
    """

    def __init__(
        self,
        student: LatentController,
        cfg: DistillCfg,
        *,
        num_envs: int,
        device: str,
        teacher: Callable[[TensorDict], torch.Tensor] | None = None,
        partitions: int = 1,
        distributed: bool = False,
    ) -> None:
        self.student = student.to(device)
        self.teacher = teacher
        """Labels of every world's state, (N, A); ``None``: steps are stored with :meth:`record` directly."""
        self.distributed = distributed
        """Average gradients over torchrun ranks (each rank distils on its own simulation)."""
        self.cfg = cfg
        self.device = device
        self.optimizer = torch.optim.Adam(student.parameters(), lr=cfg.learning_rate)
        T, d = cfg.num_steps_per_env, student.dims
        self.state = torch.zeros(T, num_envs, student.input_dim, device=device)
        self.goal = torch.zeros(T, num_envs, d["goal"], device=device)
        self.cue = torch.zeros(T, num_envs, d["cue"], device=device)
        self.label = torch.zeros(T, num_envs, d["action"], device=device)
        self.keep = torch.zeros(T, num_envs, device=device)
        """1 where step t continues the episode of step t-1 (the smoothness mask)."""
        self.step = 0
        self._continues = torch.zeros(num_envs, device=device)
        self.iteration = 0
        self.partitions = partitions
        self._gap = torch.zeros(partitions, device=device)
        """Per-teacher squared action error, mean over the rollout's steps (on the device until update)."""
        self._pending: tuple[torch.Tensor, ...] | None = None

    # ------------------------------------------------------------------ rsl_rl's algorithm interface
    @torch.no_grad()
    def act(self, obs: TensorDict) -> torch.Tensor:
        """The student's action for every world (DAgger); the teacher labels the same states for the step.

        Raises:
            RuntimeError: Without a ``teacher`` (then store steps with :meth:`record`).
        """
        if self.teacher is None:
            raise RuntimeError("LatentDistillation.act needs a teacher to label the states (teacher=...)")
        state, goal, cue = self.student.state_of(obs), obs["goal"], obs["object_cue"]
        action = self.student_action(state, goal, cue)
        label = self.teacher(obs)
        self._gap += (action - label).square().sum(-1).view(-1, self.partitions).mean(0) / self.cfg.num_steps_per_env
        self._pending = (state, goal, cue, label)
        return action

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """Store the labelled states of the step :meth:`act` acted on (episode ends cut the smoothness term)."""
        self.record(*self._pending, dones)

    def compute_returns(self, obs: TensorDict) -> None:
        """Nothing to bootstrap (rsl_rl's interface)."""

    def train_mode(self) -> None:
        """Training mode of the student."""
        self.student.train()

    def eval_mode(self) -> None:
        """Evaluation mode of the student."""
        self.student.eval()

    def get_policy(self) -> LatentController:
        """The student."""
        return self.student

    def broadcast_parameters(self) -> None:
        """Rank 0's student and normalizer statistics on every torchrun rank."""
        broadcast_module(self.student)

    def save(self) -> dict:
        """The checkpoint entries of the algorithm: the student, the optimizer, the β schedule's iteration."""
        return {
            "student_state_dict": self.student.state_dict(),
            "optimizer_state_dict": self.optimizer.state_dict(),
            "alg_iteration": self.iteration,
        }

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        """Restore :meth:`save`; returns whether the iteration is to be restored (rsl_rl's contract)."""
        self.student.load_state_dict(loaded_dict["student_state_dict"], strict=strict)
        self.optimizer.load_state_dict(loaded_dict["optimizer_state_dict"])
        resume = True if load_cfg is None else bool(load_cfg.get("iteration"))
        if resume:
            self.iteration = int(loaded_dict["alg_iteration"])
        return resume

    # ------------------------------------------------------------------ storage and update
    @torch.no_grad()
    def student_action(self, state: torch.Tensor, goal: torch.Tensor, cue: torch.Tensor) -> torch.Tensor:
        """The student's action for the simulation (mean or sample of the posterior, decoded)."""
        h = self.student.normalize(state)
        mu, log_std = self.student.encode(h, goal, cue)
        z = mu if self.cfg.act_with == "encoder_mean" else mu + torch.exp(log_std) * torch.randn_like(mu)
        return self.student.decode(h, z)

    def record(
        self, state: torch.Tensor, goal: torch.Tensor, cue: torch.Tensor, label: torch.Tensor, dones: torch.Tensor
    ) -> None:
        """Store one step: the observation the student acted on, the teacher label, the episode ends it caused."""
        t = self.step
        self.state[t], self.goal[t], self.cue[t], self.label[t] = state, goal, cue, label
        self.keep[t] = self._continues
        self._continues = 1.0 - dones.float()
        self.step += 1

    def update(self) -> dict[str, float | torch.Tensor]:
        """Epochs of minibatch updates on the stored rollout; returns mean losses (and the per-teacher gap)."""
        if self.step != self.cfg.num_steps_per_env:
            raise RuntimeError(f"rollout holds {self.step} steps, expected {self.cfg.num_steps_per_env}")
        cfg, student = self.cfg, self.student
        student.update_normalizer(self.state.flatten(0, 1))
        beta = cfg.beta(self.iteration)
        n_env = self.state.shape[1]
        per_mb = cfg.envs_per_mini_batch(n_env)
        totals = {"action_mse": 0.0, "kl": 0.0, "smoothness": 0.0, "loss": 0.0}
        updates = 0
        for _ in range(cfg.num_learning_epochs):
            for cols in torch.randperm(n_env, device=self.device).split(per_mb):
                losses = self.losses(
                    self.state[:, cols],
                    self.goal[:, cols],
                    self.cue[:, cols],
                    self.label[:, cols],
                    self.keep[:, cols],
                    beta,
                )
                self.optimizer.zero_grad()
                losses["loss"].backward()
                if self.distributed:
                    average_gradients(student.parameters())
                nn.utils.clip_grad_norm_(student.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                for k in totals:
                    totals[k] += losses[k].item()
                updates += 1
        self.step = 0
        self.iteration += 1
        out: dict[str, float | torch.Tensor] = {k: v / updates for k, v in totals.items()}
        out["beta"] = beta
        out["student_teacher_action_mse"], self._gap = self._gap, torch.zeros_like(self._gap)
        return out

    def losses(
        self,
        state: torch.Tensor,
        goal: torch.Tensor,
        cue: torch.Tensor,
        label: torch.Tensor,
        keep: torch.Tensor,
        beta: float,
    ) -> dict[str, torch.Tensor]:
        """Loss terms on a (T, n, ·) block of whole environment columns."""
        student, cfg = self.student, self.cfg
        h = student.normalize(state)
        mu_q, log_std_q = student.encode(h, goal, cue)
        mu_p, log_std_p = student.prior_params(h)
        z = mu_q + torch.exp(log_std_q) * torch.randn_like(mu_q)
        action = student.decode(h, z)
        action_mse = (action - label).square().sum(-1).mean()
        kl_dim = diag_gaussian_kl(mu_q, log_std_q, mu_p, log_std_p)
        if cfg.free_bits > 0:
            kl = kl_dim.flatten(0, -2).mean(0).clamp_min(cfg.free_bits).sum()
        else:
            kl = kl_dim.sum(-1).mean()
        jump = (mu_q[1:] - mu_q[:-1]).square().sum(-1)
        mask = keep[1:]
        smoothness = (jump * mask).sum() / mask.sum().clamp_min(1.0)
        loss = action_mse + beta * kl + cfg.smoothness * smoothness
        return {"loss": loss, "action_mse": action_mse, "kl": kl, "smoothness": smoothness}
