"""Stopping a run on a signal without losing the iteration in flight.

The signals are SIGINT (Ctrl-C), SIGTERM (a scheduler's preemption) and SIGHUP (the terminal or ssh session
closing). During :meth:`RolloutLoop.learn <tacbpm.runners.loop.RolloutLoop.learn>` the first signal only asks the
loop to stop: it finishes the iteration in flight, saves a checkpoint of it, closes the MCAP log and raises
:class:`RunInterrupted`, which the CLIs turn into one line saying where to resume and exit code 128 + signal
(130, 143, 129 for SIGHUP). A second signal stops at once (a save in progress removes its ``.tmp``); a SIGTERM
within a second of the first is the same request (a scheduler signalling the whole job while a parent forwards
its own). Outside the loop (while the environment is built) :func:`interrupting_signals` makes SIGTERM and SIGHUP
act like Ctrl-C, so a run that had not started cleans up its folder either way. A process that runs such a run as
its child (``tacbpm-pipeline``) forwards the signals to it and waits for its save with :class:`ForwardedSignals`.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)
"""The signals a run stops on gracefully (SIGHUP where the platform has it: a closed terminal or ssh session
would otherwise end the run at once, losing up to ``save_interval`` iterations)."""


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
    """SIGINT, SIGTERM and SIGHUP raise :class:`RunInterrupted` at once (no checkpoint) inside the block."""

    def handler(signum: int, _frame: FrameType | None) -> None:
        raise RunInterrupted(signum)

    previous = _install(handler)
    try:
        yield
    finally:
        _restore(previous)


class StopRequest:
    """Inside ``with StopRequest() as stop:`` the first SIGINT/SIGTERM/SIGHUP sets ``stop.signum``; a second raises."""

    REPEAT_WINDOW_S = 1.0
    """A SIGTERM this soon after the first is the same stop request: a scheduler that signals every process of
    the job (SLURM, systemd) while a parent (``tacbpm-pipeline``) forwards its own reaches the run twice at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._first = 0.0
        self._previous: dict[int, object] | None = None

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.signum is not None:
            repeat = signum == self.signum == signal.SIGTERM and time.monotonic() - self._first < self.REPEAT_WINDOW_S
            if repeat:
                return
            raise RunInterrupted(signum)
        self.signum, self._first = signum, time.monotonic()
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
        device = "cuda" if torch.distributed.get_backend() == "nccl" else "cpu"  # NCCL reduces device tensors
        flag = torch.tensor([self.signum or 0], dtype=torch.int64, device=device)
        torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
        return int(flag.item()) or None

    def __enter__(self) -> StopRequest:
        self._previous = _install(self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        _restore(self._previous)


class ForwardedSignals:
    """Inside ``with ForwardedSignals() as signals:`` SIGINT, SIGTERM and SIGHUP go to the children :meth:`run` runs.

    Each child runs in a session of its own, so a Ctrl-C at the terminal (sent to the caller's process group)
    reaches it once, through the caller: the first signal lets every running child save its iteration in flight
    and exit (the caller goes on waiting for them), a second stops them at once, a third kills them. SIGHUP (the
    terminal closed) is forwarded as SIGTERM. ``signum`` keeps the first signal, for the caller to stop before its
    next child; a second signal while no child runs raises :class:`RunInterrupted` at once, and a child started
    after a signal gets it as it starts. :meth:`run` may be called from several threads at once (the pipeline's
    ``--jobs``): the signal reaches every child then running.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    """The signals forwarded."""

    def __init__(self) -> None:
        self.signum: int | None = None
        """The first signal received (``None``: none yet)."""
        self.children: set[subprocess.Popen] = set()
        """The children running now."""
        self._lock = threading.Lock()
        self._count = 0
        self._previous: dict[int, object] = {}

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        self.signum = self.signum or signum
        self._count += 1
        running = [c for c in list(self.children) if c.returncode is None]
        if not running and self._count > 1:
            raise RunInterrupted(self.signum)
        for child in running:
            if self._count >= 3:
                child.kill()
            else:
                self._forward(child, signum)

    @staticmethod
    def _forward(child: subprocess.Popen, signum: int) -> None:
        child.send_signal(signal.SIGTERM if signum == signal.SIGHUP else signum)  # a hangup: save and stop

    def run(self, cmd: list[str], prefix: str | None = None) -> int:
        """Run ``cmd`` until it exits; returns its exit code.

        With ``prefix``, each line the child writes (stdout and stderr) is printed with ``prefix`` before it, so
        children running at once can be told apart. If the caller fails meanwhile (a third signal, an error), the
        child gets SIGTERM and is waited for: it saves and stops, never left behind as an orphan.
        """
        piped = {"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT, "text": True} if prefix is not None else {}
        child = subprocess.Popen(cmd, start_new_session=True, **piped)  # no terminal's signal reaches it directly
        with self._lock:
            self.children.add(child)
        if self.signum is not None:  # came while it started
            self._forward(child, self.signum)
        try:
            if prefix is not None:
                for line in child.stdout:
                    print(f"{prefix}{line}", end="" if line.endswith("\n") else "\n", flush=True)
            return child.wait()
        finally:
            if child.poll() is None:
                child.terminate()
                child.wait()
            with self._lock:
                self.children.discard(child)

    def __enter__(self) -> ForwardedSignals:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
