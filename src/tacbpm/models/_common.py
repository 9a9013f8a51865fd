"""Pieces shared by our rsl_rl-compatible models."""

from __future__ import annotations

import torch
import torch.nn as nn
from rsl_rl.modules import HiddenState


def scale_last_layer(mlp: nn.Module, scale: float) -> None:
    """Multiply the output layer's weights by ``scale`` and zero its bias (0: the head starts at zero)."""
    last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.mul_(scale)
        last.bias.zero_()


class FeedForwardModel(nn.Module):
    """The recurrent-state part of rsl_rl's model interface, for models without recurrent state."""

    is_recurrent: bool = False

    def reset(self, dones: torch.Tensor | None = None, hidden_state: HiddenState = None) -> None:
        """No recurrent state."""

    def get_hidden_state(self) -> HiddenState:
        """No recurrent state."""
        return None

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        """No recurrent state."""
