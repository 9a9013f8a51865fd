"""Test helpers for environment authors: catch host reads in code that must stay on the device.

    from tacbpm_tasks.testing import forbid_host_reads
    with forbid_host_reads():
        env.step(actions)          # raises HostReadError at the first synchronizing torch op

A host read (``.item()``, ``bool(t)``, ``int(t)``, ``nonzero``, boolean-mask indexing, ``unique``, a copy from
the GPU to the host, ...) makes the CPU wait for the GPU, so it cannot queue the next kernels while the
physics runs. The guard sees torch operations only, through a ``TorchDispatchMode``; on CPU it cannot see
``.tolist()``/``.numpy()`` of CPU tensors (no operator runs), which ``torch.cuda.set_sync_debug_mode``
catches on a GPU (``tools/bench_env.py`` counts those per step).
"""

from __future__ import annotations

import torch
from torch.utils._python_dispatch import TorchDispatchMode

aten = torch.ops.aten

_ALWAYS = {
    aten._local_scalar_dense,  # .item(), bool(), int(), float()
    aten.is_nonzero,
    aten.equal,
    aten.nonzero,
    aten.argwhere,
    aten.masked_select,
    aten._unique,
    aten._unique2,
    aten.unique_dim,
    aten.unique_consecutive,
    aten.unique_dim_consecutive,
}
"""Operators whose result (or shape) depends on tensor values: they always wait for the device."""
_INDEXING = {aten.index, aten.index_put, aten.index_put_, aten._index_put_impl_}
"""Indexing is a host read when an index is a boolean mask (its shape depends on the values)."""


class HostReadError(RuntimeError):
    """A torch operation that reads device values on the host ran inside :class:`forbid_host_reads`."""


class forbid_host_reads(TorchDispatchMode):  # noqa: N801 (used like a context-manager function)
    """Raise :class:`HostReadError` on any synchronizing torch operation while active."""

    def __torch_dispatch__(self, func: object, types: object, args: tuple = (), kwargs: dict | None = None) -> object:
        kwargs = kwargs or {}
        packet = func.overloadpacket
        if packet in _ALWAYS:
            raise HostReadError(f"host read: {packet.__name__}")
        if packet in _INDEXING:
            indices = args[1] if len(args) > 1 else kwargs.get("indices", ())
            if any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in indices):
                raise HostReadError(f"host read: boolean-mask {packet.__name__}")
        tensor_repeats = len(args) == 1 or (len(args) > 1 and isinstance(args[1], torch.Tensor))
        if packet is aten.repeat_interleave and tensor_repeats:
            raise HostReadError("host read: repeat_interleave with tensor repeats")
        if packet in (aten._to_copy, aten.copy_):
            src = args[1] if packet is aten.copy_ else args[0]
            dst = args[0].device if packet is aten.copy_ else kwargs.get("device")
            on_device = isinstance(src, torch.Tensor) and src.device.type != "cpu"
            if on_device and dst is not None and torch.device(dst).type == "cpu":
                raise HostReadError(f"host read: {packet.__name__} from {src.device} to the host")
        return func(*args, **kwargs)
