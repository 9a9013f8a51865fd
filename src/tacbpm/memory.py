"""World counts that fit a GPU: ``--num-envs auto``, and what to do when a run runs out of device memory.

The estimate per 1000 worlds is the environment's device memory measured by ``tools/bench_env.py`` on an
H100 (520 MiB per 1k worlds at 1024 worlds, ``results/bench_h100_3691091.json``: the largest per-world figure
measured, fixed costs included) plus the training's rollout storage, counted from the run's horizon with
:data:`STORAGE_FLOATS` observation, action and return values per world and step, twice (the storage and the
minibatch being read), plus :data:`FIXED_MIB` for the CUDA context, the networks, the optimizer and the
allocator's cache, measured on an H200. :data:`MARGIN` of the free memory is kept back for fragmentation and
what the estimate misses. Not yet checked on a small card: the out-of-memory line says which
count would fit by the same estimate, so a run that does not fit says what to try.
"""

from __future__ import annotations

from collections.abc import Callable

ENV_MIB_PER_1K = 520.0
"""Device memory of the environment per 1000 worlds [MiB] (H100 bench, 1024 worlds, commit 3691091)."""
STORAGE_FLOATS = 1024
"""Float32 values a rollout stores per world and step (student, goal, cue, privileged and critic groups,
actions, log-probabilities, values, returns: ~700 for the default hand), rounded up."""
MARGIN = 0.15
"""Share of the free device memory not planned for."""
FIXED_MIB = 1300.0
"""Device memory of a training process besides its worlds and rollout [MiB]. The first H200 smoke (69eb445,
``results/campaign/attempts.jsonl``) measured 6043 MiB at nvidia-smi's peak for one iteration of downstream_paper at
8192 worlds, where the per-world figures give 4768; the whole gap is counted as fixed, so below 8192 worlds (the
largest count ``auto`` picks at the presets) the estimate errs high."""


def planned_worlds(free_mib: float, num_steps: int) -> int:
    """Worlds that ``free_mib`` of device memory holds by the estimate (the margin kept back)."""
    return max(0, int((free_mib * (1 - MARGIN) - FIXED_MIB) / mib_per_1k_worlds(num_steps) * 1000))


def mib_per_1k_worlds(num_steps: int) -> float:
    """Estimated device memory of a training run per 1000 worlds [MiB] with a rollout of ``num_steps``."""
    return ENV_MIB_PER_1K + 2 * num_steps * STORAGE_FLOATS * 4 * 1000 / 2**20


def device_card(device: str) -> str:
    """The name of the card ``device`` is (``torch.cuda.get_device_name``: ``NVIDIA H100 80GB HBM3``), or ``CPU``.

    What checkpoints, tables and campaign records name.
    """
    import torch

    device = torch.device(device)
    return torch.cuda.get_device_name(device) if device.type == "cuda" else "CPU"


def free_device_mib(device: str) -> tuple[float, float]:
    """(free, total) device memory [MiB] of ``device`` (a CUDA device)."""
    import torch

    free, total = torch.cuda.mem_get_info(torch.device(device))
    return free / 2**20, total / 2**20


def fit_num_envs(
    device: str, configured: int, *, num_steps: int, step: int, valid: Callable[[int], bool]
) -> tuple[int, str]:
    """The largest world count up to ``configured`` that fits ``device``'s free memory and ``valid`` accepts.

    Args:
        device: ``cpu`` (the configured count is kept: host memory is not planned) or ``cuda:N``.
        configured: The preset's or the flag's count, the most ``auto`` picks (presets are tuned at it).
        num_steps: The rollout's horizon (its storage grows with it).
        step: Counts are multiples of this (the teachers' partitions).
        valid: Whether a count suits the rest of the config (batch and minibatch sizes).

    Returns:
        The count and the line that says why.

    Raises:
        ValueError: If not even ``step`` worlds fit, or no count is valid.
    """
    if not device.startswith("cuda"):
        return configured, f"--num-envs auto: {configured} worlds (the config's; on {device} no device memory to plan)"
    free, total = free_device_mib(device)
    per_1k = mib_per_1k_worlds(num_steps)
    fits = planned_worlds(free, num_steps)
    for n in range(min(configured, fits) // step * step, 0, -step):
        if valid(n):
            return n, (
                f"--num-envs auto: {n} worlds ({free / 1024:.1f} of {total / 1024:.1f} GiB free on {device}; about "
                f"{per_1k:.0f} MiB per 1k worlds and {FIXED_MIB:.0f} MiB fixed, {100 * MARGIN:.0f} % kept back; the "
                f"config asks for {configured})"
            )
    raise ValueError(
        f"--num-envs auto: {free / 1024:.1f} GiB free on {device} fit about {fits} worlds (at {per_1k:.0f} MiB per "
        f"1k and {FIXED_MIB:.0f} fixed), and no count up to {min(configured, fits)} suits the config's batch sizes; "
        "free the device or lower --agent.mini-batch-size"
    )


def available_host_mib() -> float | None:
    """Host memory available to a new allocation [MiB] (``MemAvailable`` of ``/proc/meminfo``; ``None``: unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_host_memory(device: str, num_envs: int, *, num_steps: int) -> None:
    """Refuse a CPU run whose worlds cannot fit the host's available memory by the estimate (:func:`mib_per_1k_worlds`).

    The estimate is the GPU's (Warp's arrays are the same size on the CPU); it is the largest per-world figure
    measured, fixed costs included, so it errs high at large counts, and no margin is kept back: what it refuses is
    a count far past the host (``--num-envs 2000000``), which would otherwise end under the kernel's
    out-of-memory killer instead of with a line.

    Raises:
        ValueError: Naming the memory the count needs, what is available, and the count that fits.
    """
    if not device.startswith("cpu"):
        return
    available = available_host_mib()
    per_1k = mib_per_1k_worlds(num_steps)
    needed = per_1k * num_envs / 1000
    if available is None or needed <= available:  # no margin kept back: refused are counts that cannot fit
        return
    fits = int(available / per_1k * 1000)
    raise ValueError(
        f"--num-envs {num_envs} needs about {needed / 1024:.1f} GiB of host memory ({per_1k:.0f} MiB per 1k worlds); "
        f"{available / 1024:.1f} GiB are available: at most about {fits} worlds fit on the CPU"
    )


def out_of_memory_line(err: BaseException, *, num_steps: int = 16) -> str:
    """What to do after the device ran out of memory: the world count its free memory fits, by the estimate.

    The free memory is read once this process has given its cached blocks back (what another run would get).
    """
    import torch

    torch.cuda.empty_cache()
    device = f"cuda:{torch.cuda.current_device()}"
    free, total = free_device_mib(device)
    fits = planned_worlds(free, num_steps)
    first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return (
        f"out of device memory ({first[:120]}); {free / 1024:.1f} of {total / 1024:.1f} GiB of {device} are free now, "
        f"about {fits} worlds by the estimate: rerun with --num-envs auto (or fewer worlds)"
    )


def is_out_of_memory(err: BaseException) -> bool:
    """Whether ``err`` is torch's or Warp's out-of-device-memory error."""
    import torch

    text = str(err)
    return isinstance(err, torch.cuda.OutOfMemoryError) or (
        isinstance(err, RuntimeError) and ("out of memory" in text or "Failed to allocate" in text)
    )
