"""Run an exported policy on a real hand at a fixed rate (onnxruntime).

    rt = DeployRuntime("policy.onnx", calibration="calibration.yaml")
    rt.run(read_sensors=my_read, write_targets=my_write, goal=lambda: goal_quat, rate_hz=20)

``read_sensors()`` returns ``(joint_pos [rad] (J,), pad_force (P,), pad_position (P, 3))`` in the frame
layout of docs/deploy.md: joints in the policy's order, pads thumb first, raw sensor
readings (the calibration maps them to newtons and metres in each pad's frame); a graph of a taxel policy
also takes ``taxels=`` (P, rows, cols, 3) [N] each step, zeroed where the processed pad reads no contact (the
simulation's dead-band). The runtime keeps the
frame history, repeats the simulation's tactile processing (EMA, threshold, hold-last-position),
normalizes and clips as in simulation, and never sends a target from a bad frame or a bad output: a frame
of the wrong size or with non-finite values raises :class:`FrameError` from :meth:`step`, a policy output
with a non-finite value (clipping keeps NaN) raises :class:`PolicyOutputError` (a :class:`FrameError`), and
neither changes the runtime's state; :meth:`run` then holds the last safe target, passes the error to
``on_error`` and logs a warning the first time each kind happens.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tacbpm.deploy.calibration import Calibration
from tacbpm.deploy.export import read_metadata
from tacbpm.deploy.tactile_filter import TactileFilter

_LOG = logging.getLogger(__name__)


class FrameError(ValueError):
    """A sensor frame that must not reach the policy (wrong size, non-finite values)."""


class PolicyOutputError(FrameError):
    """A frame whose policy output must not reach the hand: a non-finite target (NaN or inf weights, a diverged policy).

    Like a bad frame, it leaves the runtime's state as it was.
    """


class DeployRuntime:
    """Frame history + tactile processing + the ONNX policy."""

    def __init__(self, onnx_path: str | Path, *, calibration: str | Path | Calibration | None = None) -> None:
        import onnxruntime as ort

        self.meta = read_metadata(onnx_path)
        self.session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
        self._inputs = {i.name for i in self.session.get_inputs()}
        """The graph's inputs (a prior-mean graph reads no goal and has no ``goal`` input)."""
        m = self.meta
        self.H, self.J, self.P, self.G = m["history"], len(m["joint_names"]), len(m["pad_names"]), m["goal_dim"]
        self.lower = np.asarray(m["lower"], dtype=np.float32)
        self.upper = np.asarray(m["upper"], dtype=np.float32)
        self.dt = float(m["control_dt"])
        if calibration is not None and not isinstance(calibration, Calibration):
            calibration = Calibration.load(calibration)
        self.calibration = calibration
        self.tactile = TactileFilter(self.P, smoothing=m["tactile_smoothing"], threshold=m["tactile_threshold"])
        self.taxel_shape = (self.P, *m["taxels"]["grid"][1:], 3) if "taxels" in m else None
        """Shape of the ``taxels`` frame the graph takes; ``None``: it takes none."""
        self.last_target: np.ndarray | None = None
        """The last target sent (held when a frame is rejected)."""
        self._hist: dict[str, np.ndarray] | None = None

    def _check(self, name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float32)
        if arr.shape != shape:
            raise FrameError(f"{name} has shape {arr.shape}, expected {shape}")
        if not np.isfinite(arr).all():
            raise FrameError(f"{name} has non-finite values: {arr}")
        return arr

    def reset(self, joint_pos: np.ndarray, targets: np.ndarray | None = None) -> None:
        """Start a new episode from the current joint positions (history filled with this frame)."""
        q = self._check("joint_pos", joint_pos, (self.J,))
        u = q if targets is None else self._check("targets", targets, (self.J,))
        self.tactile.reset()
        self._hist = {
            "joint_pos": np.repeat(q[None], self.H, 0),
            "prev_targets": np.repeat(u[None], self.H, 0),
            "pad_force": np.zeros((self.H, self.P), np.float32),
            "pad_position": np.zeros((self.H, self.P, 3), np.float32),
        }
        self.last_target = u.copy()

    def step(
        self,
        joint_pos: np.ndarray,
        pad_force: np.ndarray,
        pad_position: np.ndarray,
        goal: np.ndarray,
        *,
        taxels: np.ndarray | None = None,
        processed_tactile: bool = False,
    ) -> np.ndarray:
        """One control step: validate, process tactile, run the policy on the new history, check its output.

        The new history (and tactile filter state) is kept only when the target is sent.

        Args:
            joint_pos: Measured joint positions [rad], (J,).
            pad_force: Raw (or, with ``processed_tactile``, already processed) pad forces, (P,).
            pad_position: Raw (or processed) contact points, (P, 3).
            goal: Task input, (G,).
            taxels: The taxel grids [N], (P, rows, cols, 3): required by (and only by) a taxel policy's graph.
            processed_tactile: The tactile readings are already smoothed/thresholded (replaying simulation).

        Returns:
            The next servo targets [rad], (J,), clipped to the joint limits.

        Raises:
            FrameError: For a frame of the wrong size or with non-finite values (nothing is updated).
            PolicyOutputError: If the graph returns a non-finite target (nothing is updated: the history, the
                tactile filter and :attr:`last_target` stay as they were).
        """
        q = self._check("joint_pos", joint_pos, (self.J,))
        f = self._check("pad_force", pad_force, (self.P,))
        p = self._check("pad_position", pad_position, (self.P, 3))
        g = self._check("goal", goal, (self.G,))
        if (taxels is None) != (self.taxel_shape is None):
            need = f"taxels of shape {self.taxel_shape}" if self.taxel_shape else "no taxels"
            raise FrameError(f"this policy takes {need}; got {'none' if taxels is None else 'taxels'}")
        grid = self._check("taxels", taxels, self.taxel_shape) if taxels is not None else None
        saved = self._hist, self.last_target, self.tactile.force_state.copy(), self.tactile.position_state.copy()
        if self._hist is None:
            self.reset(q)
        if not processed_tactile:
            if self.calibration is not None:
                f, p = self.calibration.tactile(f, p)
            f, p = self.tactile.update(f, p)
        frame = {"joint_pos": q, "pad_force": f, "pad_position": p}
        hist = {k: np.concatenate((v[1:], frame[k][None]), 0) if k in frame else v for k, v in self._hist.items()}
        feeds = {k: v[None].astype(np.float32) for k, v in hist.items()}
        feeds["goal"] = g[None]
        if grid is not None:
            feeds["taxels"] = (grid * (f > 0)[:, None, None, None])[None]  # the pad's dead-band
        feeds = {k: v for k, v in feeds.items() if k in self._inputs}
        target = self.session.run(["target"], feeds)[0][0]
        bad = ~np.isfinite(target)
        if bad.any():  # np.clip keeps NaN: the frame is dropped as a bad sensor frame is
            self._hist, self.last_target, self.tactile.force_state, self.tactile.position_state = saved
            joints = [self.meta["joint_names"][j] for j in np.flatnonzero(bad)]
            raise PolicyOutputError(
                f"the policy returned {len(joints)} non-finite target(s) ({', '.join(joints[:3])}"
                f"{', ...' if len(joints) > 3 else ''}); not sent (a diverged policy or a broken graph?)"
            )
        target = np.clip(target, self.lower, self.upper)
        hist["prev_targets"] = np.concatenate((hist["prev_targets"][1:], target[None]), 0)
        self._hist, self.last_target = hist, target
        return target

    def run(
        self,
        *,
        read_sensors: Callable[[], tuple],
        write_targets: Callable[[np.ndarray], None],
        goal: Callable[[], np.ndarray],
        rate_hz: float | None = None,
        max_steps: int | None = None,
        on_error: Callable[[FrameError], None] | None = None,
    ) -> int:
        """Fixed-rate loop (default: the policy's 20 Hz); returns the steps run.

        A bad frame or a non-finite policy output (:class:`FrameError`, :class:`PolicyOutputError`) holds the
        last safe target: the error goes to ``on_error``, and the first of each kind is logged as a warning.
        Before any target was sent (no :meth:`reset`, a bad first frame) there is none to hold, and it raises.
        """
        period = 1.0 / rate_hz if rate_hz else self.dt
        steps, deadline = 0, time.perf_counter()
        warned: set[type] = set()
        while max_steps is None or steps < max_steps:
            try:
                q, f, p = read_sensors()
                target = self.step(q, f, p, goal())
            except FrameError as err:
                if on_error is not None:
                    on_error(err)
                if self.last_target is None:
                    raise
                if type(err) not in warned:
                    warned.add(type(err))
                    _LOG.warning("step %d: %s; holding the last safe target (later ones: on_error only)", steps, err)
                target = self.last_target
            write_targets(target)
            steps += 1
            deadline += period
            time.sleep(max(0.0, deadline - time.perf_counter()))
        return steps

    def dry_run(self, rollout: str | Path, world: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Feed a recorded simulation rollout (``tacbpm-play --record``) through the runtime.

        Each recorded frame (joints, processed tactile, goal) goes through :meth:`step` with the frame
        history of the recording (the targets the simulation actually sent), and the result is compared
        with the target the simulation sent next. Steps where the episode ended are skipped. A rollout
        recorded with ``randomization.obs_delay`` or ``tactile_delay`` on carries each world's delays
        (``delays``); its frames are fed as late as the policy read them (an episode's first frame until it
        has enough of its own), so the runtime's history is the simulation's.

        Returns:
            (targets the runtime computes, targets recorded in simulation), each (steps, J).

        Raises:
            ValueError: For a rollout recorded with an action delay (the runtime sends each target at once).
        """
        from tacbpm.logging.rollout import read_rollout

        config, steps, episodes = read_rollout(rollout)
        steps = list(steps)
        coords = config.get("joint_coords", list(range(self.J)))
        ended = {e["step"] for e in episodes if e["world"] == world}
        ours, recorded = [], []
        self._hist, start = None, 0
        for i, (frame, nxt) in enumerate(itertools.pairwise(steps)):
            obs_delay, tactile_delay, _, action_delay = (
                (int(d) for d in np.asarray(frame["delays"])[world]) if "delays" in frame else (0, 0, 0, 0)
            )
            if action_delay:
                raise ValueError(
                    f"{rollout}: recorded with an action delay of {action_delay} steps (world {world}); the runtime "
                    "sends each target at once: record the dry run's rollout with randomization.action_delay (0, 0)"
                )
            if self._hist is None or frame["step"] in ended:
                start = i  # a new episode: its delay lines (and the history) start full of its first frame
            seen, felt = steps[max(start, i - obs_delay)], steps[max(start, i - tactile_delay)]
            q = np.asarray(seen["joint_q"], dtype=np.float32)[world][coords]
            u = np.asarray(frame["joint_targets"], dtype=np.float32)[world]  # its own targets: never late
            if start == i:
                self.reset(q, u)
            self._hist["prev_targets"][-1] = u  # the target the simulation sent for this frame
            target = self.step(
                q,
                np.asarray(felt["tactile_force"])[world],
                np.asarray(felt["tactile_position"])[world],
                np.asarray(frame["goal"])[world],
                processed_tactile=True,
            )
            if nxt["step"] not in ended:
                ours.append(target)
                recorded.append(np.asarray(nxt["joint_targets"])[world])
        return np.asarray(ours), np.asarray(recorded)
