"""The simulation's tactile pad model in numpy, for the real hand (same smoothing, threshold, hold-last-position).

Mirrors ``tacbpm_tasks.sim.tactile.tactile_update_kernel`` without its randomization (gain 1, no noise or
dropout): the real sensor's noise is real. Inputs are calibrated normal-force magnitudes [N] and contact
points [m] already in each pad's frame (what a tactile pad reports); a test checks equality with the kernel.
"""

from __future__ import annotations

import numpy as np


class TactileFilter:
    """EMA smoothing, hold-last-position on release, and zero output below the force threshold."""

    def __init__(self, num_pads: int, *, smoothing: float, threshold: float) -> None:
        self.alpha, self.threshold = float(smoothing), float(threshold)
        self.force_state = np.zeros(num_pads, dtype=np.float32)
        self.position_state = np.zeros((num_pads, 3), dtype=np.float32)

    def reset(self) -> None:
        """Forget all contacts (episode start)."""
        self.force_state[:] = 0.0
        self.position_state[:] = 0.0

    def update(self, force: np.ndarray, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One control step; ``force`` (P,) [N] with 0 meaning no contact, ``position`` (P, 3) [m], pad frames.

        Returns:
            Reported forces (P,) and positions (P, 3), both zero below the threshold.
        """
        force = np.asarray(force, dtype=np.float32)
        position = np.asarray(position, dtype=np.float32)
        prev = self.force_state.copy()
        self.force_state = self.alpha * force + (1.0 - self.alpha) * prev
        contact = force > 0.0
        continuing = contact & (prev >= self.threshold)
        blended = self.alpha * position + (1.0 - self.alpha) * self.position_state
        self.position_state = np.where(
            continuing[:, None], blended, np.where(contact[:, None], position, self.position_state)
        )
        shown = self.force_state >= self.threshold
        return np.where(shown, self.force_state, 0.0).astype(np.float32), np.where(
            shown[:, None], self.position_state, 0.0
        ).astype(np.float32)
