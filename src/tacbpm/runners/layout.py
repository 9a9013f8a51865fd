"""What the method reads of an environment's observation layout: the tactile channels and the taxel grids."""

from __future__ import annotations

from rsl_rl.env import VecEnv


def tactile_slices(env: VecEnv, *, taxels: bool = False) -> list[tuple[int, int]]:
    """(start, stop) of the tactile channels of the student state (from the environment's layout).

    With ``taxels`` also the grids that follow the state in a taxel controller's input (all of them).
    """
    layout = env.obs_layout["student"]
    slices = [(s.start, s.stop) for key, s in layout.items() if key.startswith("tactile")]
    if taxels:
        state = max(s.stop for s in layout.values())
        slices.append((state, state + env.obs_layout["student_taxels"]["taxels"].stop))
    return slices


def taxel_grid(env: VecEnv) -> tuple[int, int, int]:
    """(pads, rows, cols) of the environment's taxel grids.

    Raises:
        ValueError: If the environment has no taxel grids (``env.tactile.taxels`` unset).
    """
    if env.taxel_grid is None:
        raise ValueError(
            "--model.tactile taxels needs the environment's taxel grids: set env.tactile.taxels "
            "(tacbpm-distill turns them on with the default grid)"
        )
    return env.taxel_grid
