"""Multi-process training under torchrun: one simulation per process, networks kept identical.

rsl_rl's own multi-GPU setup hard-codes NCCL and ``cuda:{LOCAL_RANK}``; :func:`init_distributed` also
covers CPU processes (gloo), which is how CI tests this path. Every runner (single PPO, the eight-teacher
mode, distillation) starts from rank 0's parameters and averages gradients over ranks, so all ranks
stay bit-identical; only rank 0 logs and writes checkpoints.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import torch


def world_size() -> int:
    """Processes of this torchrun job (1 outside torchrun)."""
    return int(os.getenv("WORLD_SIZE", "1"))


def init_distributed(device: str) -> dict | None:
    """Start the process group from torchrun's environment; rsl_rl's ``multi_gpu`` dict, ``None`` for one process.

    NCCL on ``cuda:{LOCAL_RANK}``, gloo on CPU.

    Raises:
        ValueError: If a GPU rank was given another device than ``cuda:{LOCAL_RANK}``.
    """
    size = world_size()
    if size <= 1:
        return None
    rank, local = int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0"))
    cuda = str(device).startswith("cuda")
    if cuda and str(device) != f"cuda:{local}":
        raise ValueError(f"rank {rank} must run on cuda:{local}, got {device}")
    if not torch.distributed.is_initialized():
        torch.distributed.init_process_group(backend="nccl" if cuda else "gloo", rank=rank, world_size=size)
    if cuda:
        torch.cuda.set_device(local)
    return {"global_rank": rank, "local_rank": local, "world_size": size}


def broadcast_module(module: torch.nn.Module) -> None:
    """Copy rank 0's parameters and buffers (normalizer statistics) to every rank."""
    for tensor in [*module.parameters(), *module.buffers()]:
        torch.distributed.broadcast(tensor.data, src=0)


def average_gradients(parameters: Iterable[torch.nn.Parameter]) -> None:
    """Replace each gradient by its mean over ranks (one flat all-reduce)."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.flatten() for g in grads])
    torch.distributed.all_reduce(flat, op=torch.distributed.ReduceOp.SUM)
    flat /= world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


def parameter_checksum(module: torch.nn.Module) -> float:
    """Sum of all parameters (to compare ranks)."""
    return float(sum(p.detach().double().sum() for p in module.parameters()))


def report_checksum(module: torch.nn.Module) -> None:
    """Print ``rank R parameter checksum X`` (the distributed tests compare ranks with it)."""
    print(f"rank {os.getenv('RANK', '0')} parameter checksum {parameter_checksum(module):.10e}", flush=True)
