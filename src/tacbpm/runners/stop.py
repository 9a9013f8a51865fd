"""Stopping a run on SIGINT (Ctrl-C) or SIGTERM (a scheduler's preemption) without losing the iteration in flight.

During :meth:`RolloutLoop.learn <tacbpm.runners.loop.RolloutLoop.learn>` the first signal only asks the loop to
stop: it finishes the iteration in flight, saves a checkpoint of it, closes the MCAP log and raises
:class:`RunInterrupted`, which the CLIs turn into one line saying where to resume and exit code 128 + signal
(130, 143). A second signal stops at once (a save in progress removes its ``.tmp``). Outside the loop (while
the environment is built) :func:`interrupting_signals` makes SIGTERM act like Ctrl-C, so a run that had not
started cleans up its folder either way.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals a run stops on gracefully."""


class RunInterrupted(Exception):  # noqa: N818 (it is what happened, not an error)
    """A run stopped on a signal; ``checkpoint`` is what it saved of the last finished iteration (or ``None``)."""

    def __init__(self, signum: int, checkpoint: Path | None = None) -> None:
        self.signum, self.checkpoint = signum, checkpoint
        self.run_dir: Path | None = None
        """The run it stopped (set by the CLI's run lifecycle), for the line that says where to continue."""
        super().__init__(f"stopped by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        """128 + the signal's number, as a shell reports a process the signal ended (130, 143)."""
        return 128 + self.signum


def _install(handler: object) -> dict[int, object] | None:
    """``handler`` for :data:`SIGNALS`; returns the previous handlers (``None`` off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    for s in SIGNALS:
        signal.signal(s, handler)
    return previous


def _restore(previous: dict[int, object] | None) -> None:
    for s, handler in (previous or {}).items():
        signal.signal(s, handler)


@contextmanager
def interrupting_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`RunInterrupted` at once (no checkpoint) inside the block."""

    def handler(signum: int, _frame: FrameType | None) -> None:
        raise RunInterrupted(signum)

    previous = _install(handler)
    try:
        yield
    finally:
        _restore(previous)


class StopRequest:
    """Inside ``with StopRequest() as stop:`` the first SIGINT/SIGTERM sets ``stop.signum``; a second raises."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, object] | None = None

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.signum is not None:
            raise RunInterrupted(signum)
        self.signum = signum
        print(
            f"{signal.Signals(signum).name}: stopping after the iteration in flight, with a checkpoint "
            "(again to stop at once)",
            file=sys.stderr,
            flush=True,
        )

    def agreed(self) -> int | None:
        """The signal to stop on, agreed by every rank under torchrun (one rank's signal stops them all)."""
        import torch

        if not (torch.distributed.is_available() and torch.distributed.is_initialized()):
            return self.signum
        flag = torch.tensor([self.signum or 0], dtype=torch.int64)
        if torch.distributed.get_backend() == "nccl":
            flag = flag.cuda()
        torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
        return int(flag.item()) or None

    def __enter__(self) -> StopRequest:
        self._previous = _install(self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        _restore(self._previous)
