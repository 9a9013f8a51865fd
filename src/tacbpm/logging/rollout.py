"""Rollout recordings as MCAP: every control step of every world, readable in Foxglove and by ``tacbpm-play --replay``.

Topics (JSON messages, explicit JSON schemas):

- ``/rollout/config``: the environment config and name lists (first message).
- ``/rollout/step``: per control step, for all worlds: ``joint_q`` (every joint coordinate, object pose
  included: enough to replay the scene exactly), ``joint_targets`` [rad], ``object_pose`` (palm frame,
  position [m] + quaternion xyzw), ``goal`` (the policy's goal input: rotation object → goal, or the axis
  command), ``goal_orientation`` (in-hand: the goal orientation, palm frame), ``tactile_force`` [N] (N, 5)
  and ``tactile_position`` [m] (N, 5, 3) in the pads' frames; with taxel grids on also ``taxels`` [N]
  (N, 5, rows, cols, 3): pressure, shear along the grid's rows and columns; with ``randomization.*_delay`` on
  also ``delays`` (N, 4): each world's observation, tactile, taxel and action delay [control steps].
- ``/rollout/episode``: one event per finished episode (world, success, drop, length).
- ``/rollout/taxels/world_<w>``: with taxel grids on, for the first :attr:`RolloutWriter.image_worlds` worlds,
  the picture of the five grids (heat maps and shear arrows) as ``foxglove.RawImage`` (rgb8), which
  Foxglove's Image panel shows.
"""

from __future__ import annotations

import base64
import json
import time
from pathlib import Path

import numpy as np
from mcap.writer import Writer

from tacbpm.files import named_write_errors
from tacbpm.logging.mcap_log import read_messages

_NUM = {"type": "number"}


def _matrix(depth: int) -> dict:
    schema: dict = _NUM
    for _ in range(depth):
        schema = {"type": "array", "items": schema}
    return schema


STEP_SCHEMA = {
    "type": "object",
    "properties": {
        "step": {"type": "integer"},
        "time": {"type": "number", "description": "simulation time [s]"},
        "joint_q": _matrix(2),
        "joint_targets": _matrix(2),
        "object_pose": _matrix(2),
        "goal": _matrix(2),
        "goal_orientation": _matrix(2),
        "tactile_force": _matrix(2),
        "tactile_position": _matrix(3),
        "taxels": _matrix(5),
        "delays": {**_matrix(2), "description": "per world: obs, tactile, taxel, action delay [control steps]"},
    },
    "required": ["step", "time", "joint_q"],
}
EPISODE_SCHEMA = {
    "type": "object",
    "properties": {
        "step": {"type": "integer"},
        "world": {"type": "integer"},
        "success": {"type": "boolean"},
        "drop": {"type": "boolean"},
        "length": {"type": "integer"},
    },
}
CONFIG_SCHEMA = {"type": "object"}
RAW_IMAGE_SCHEMA = {
    "title": "foxglove.RawImage",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
        },
        "frame_id": {"type": "string"},
        "width": {"type": "integer"},
        "height": {"type": "integer"},
        "encoding": {"type": "string"},
        "step": {"type": "integer", "description": "bytes per row"},
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}
"""Foxglove's raw image schema (its JSON form): the Image panel draws messages of this schema name."""


class RolloutWriter:
    """Write a rollout MCAP (see the module docstring); flushed every step, so a crash loses nothing."""

    image_worlds: int = 4
    """Worlds whose taxel pictures are recorded (the arrays are recorded for all)."""

    def __init__(self, path: str | Path, config: dict) -> None:
        self.path = Path(path)
        with named_write_errors(self.path, "the rollout recording"):
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")  # noqa: SIM115 (open for the whole rollout)
            self._w = Writer(self._file, chunk_size=256 * 1024)
            self._w.start(profile="", library="tacbpm")
        self._channels = {}
        for topic, schema, name in (
            ("/rollout/config", CONFIG_SCHEMA, "tacbpm.RolloutConfig"),
            ("/rollout/step", STEP_SCHEMA, "tacbpm.RolloutStep"),
            ("/rollout/episode", EPISODE_SCHEMA, "tacbpm.RolloutEpisode"),
        ):
            sid = self._w.register_schema(name, "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._w.register_channel(topic, "json", sid)
        self._image_schema: int | None = None
        self._write("/rollout/config", config)

    def _write(self, topic: str, payload: dict) -> None:
        now = time.time_ns()
        data = json.dumps(payload, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)).encode()
        with named_write_errors(self.path, "the rollout recording"):
            self._w.add_message(self._channels[topic], log_time=now, publish_time=now, data=data)

    def step(self, step: int, sim_time: float, **arrays: np.ndarray) -> None:
        """Record one control step (arrays as in the module docstring)."""
        self._write("/rollout/step", {"step": step, "time": sim_time, **{k: np.asarray(v) for k, v in arrays.items()}})
        with named_write_errors(self.path, "the rollout recording"):
            self._w.flush()

    def image(self, topic: str, sim_time: float, rgb: np.ndarray) -> None:
        """Record an (H, W, 3) uint8 picture on ``topic`` as ``foxglove.RawImage`` stamped with the simulation time."""
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        if rgb.ndim != 3 or rgb.shape[-1] != 3:
            raise ValueError(f"images are (height, width, 3) uint8, got shape {rgb.shape}")
        if topic not in self._channels:
            if self._image_schema is None:
                blob = json.dumps(RAW_IMAGE_SCHEMA).encode()
                self._image_schema = self._w.register_schema("foxglove.RawImage", "jsonschema", blob)
            self._channels[topic] = self._w.register_channel(topic, "json", self._image_schema)
        sec = int(sim_time)
        self._write(
            topic,
            {
                "timestamp": {"sec": sec, "nsec": round((sim_time - sec) * 1e9)},
                "frame_id": topic.rsplit("/", 1)[-1],
                "width": int(rgb.shape[1]),
                "height": int(rgb.shape[0]),
                "encoding": "rgb8",
                "step": int(rgb.shape[1] * 3),
                "data": base64.b64encode(rgb.tobytes()).decode(),
            },
        )

    def episode(self, step: int, world: int, *, success: bool, drop: bool, length: int) -> None:
        """Record a finished episode."""
        self._write(
            "/rollout/episode",
            {"step": step, "world": world, "success": bool(success), "drop": bool(drop), "length": int(length)},
        )

    def close(self) -> None:
        """Write the footer."""
        try:
            with named_write_errors(self.path, "the rollout recording"):
                self._w.finish()
        finally:
            self._file.close()


MCAP_MAGIC = b"\x89MCAP0\r\n"
"""The bytes a finished MCAP file ends with (a file cut off by a crash does not)."""


def rollout_is_complete(path: str | Path) -> bool:
    """Whether a recording was closed properly (its MCAP footer is there), not cut off mid-way."""
    with open(path, "rb") as f:
        f.seek(0, 2)
        if f.tell() < len(MCAP_MAGIC):
            return False
        f.seek(-len(MCAP_MAGIC), 2)
        return f.read() == MCAP_MAGIC


def read_rollout(path: str | Path) -> tuple[dict, list[dict], list[dict]]:
    """(config, steps, episodes) of a rollout file; tolerates a file cut off by a crash.

    Raises:
        ValueError: If the file holds no rollout.
    """
    config, steps, episodes = None, [], []
    for topic, payload in read_messages(path):
        if topic == "/rollout/config":
            config = payload
        elif topic == "/rollout/step":
            steps.append(payload)
        elif topic == "/rollout/episode":
            episodes.append(payload)
    if config is None:
        raise ValueError(f"{path} is not a tacbpm rollout recording (no /rollout/config message)")
    return config, steps, episodes
