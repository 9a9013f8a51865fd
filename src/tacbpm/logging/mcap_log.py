"""Training logs as MCAP (readable in Foxglove): an rsl_rl ``LogWriter`` and a crash-tolerant reader.

Each scalar tag is a topic ``/scalars/<tag>`` whose JSON messages are ``{"iteration": int, "value": float}``;
``/config`` holds the resolved configuration and ``/checkpoints`` one event per saved checkpoint. The
writer flushes a chunk every iteration, so a file cut off by a crash (no footer) still holds everything
up to the last iteration; :func:`read_scalars` reads such files with the non-seeking reader.

A resumed run appends a new segment to its folder (``log.mcap``, ``log.1.mcap``, ...);
:func:`read_run_scalars` merges the segments, later ones overriding repeated iterations. A finished log that is
kept (a GPU run committed with its results) is :func:`repack`-ed: the same records in large chunks, about half
the bytes.
"""

from __future__ import annotations

import dataclasses
import io
import json
import struct
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.writer import Writer
from rsl_rl.utils.log_writer import LogWriter

from tacbpm.files import named_write_errors

SCALAR_SCHEMA = {
    "type": "object",
    "properties": {"iteration": {"type": "integer"}, "value": {"type": "number"}},
    "required": ["iteration", "value"],
}
JSON_SCHEMA = {"type": "object"}


def next_segment(log_dir: Path) -> Path:
    """The first unused log segment path of a run folder."""
    path = log_dir / "log.mcap"
    k = 1
    while path.exists():
        path = log_dir / f"log.{k}.mcap"
        k += 1
    return path


def _jsonable(obj: object) -> object:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    return str(obj)


class McapLogWriter(LogWriter):
    """rsl_rl log writer that records every scalar per iteration to an MCAP file in the run folder."""

    def __init__(self, log_dir: str, **_: object) -> None:
        self.path = next_segment(Path(log_dir))
        with named_write_errors(self.path, "the MCAP log"):
            self._file = open(self.path, "wb")  # noqa: SIM115 (kept open for the whole run)
            self._writer = Writer(self._file, chunk_size=64 * 1024)
            self._writer.start(profile="", library="tacbpm")
        self._scalar_schema = self._writer.register_schema(
            "tacbpm.Scalar", "jsonschema", json.dumps(SCALAR_SCHEMA).encode()
        )
        self._json_schema = self._writer.register_schema("tacbpm.Json", "jsonschema", json.dumps(JSON_SCHEMA).encode())
        self._channels: dict[str, int] = {}
        self._closed = False

    def _channel(self, topic: str, schema: int) -> int:
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, "json", schema)
        return self._channels[topic]

    def _write(self, topic: str, schema: int, payload: dict) -> None:
        now = time.time_ns()
        data = json.dumps(payload, default=_jsonable).encode()
        with named_write_errors(self.path, "the MCAP log"):  # a full chunk goes to disk here
            self._writer.add_message(self._channel(topic, schema), log_time=now, data=data, publish_time=now)

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        """Record one scalar of iteration ``global_step``."""
        self._write(
            f"/scalars/{tag}", self._scalar_schema, {"iteration": int(global_step), "value": float(scalar_value)}
        )

    def add_json(self, topic: str, payload: dict) -> None:
        """Record a free-form JSON message (configs, events)."""
        self._write(topic, self._json_schema, payload)

    def store_config(self, env_cfg: dict | object, train_cfg: dict) -> None:
        """Record the environment and training configuration."""
        self.add_json("/config", {"env": env_cfg, "train": train_cfg})
        self.flush()

    def save_model(self, model_path: str, it: int) -> None:
        """Record a checkpoint event."""
        self.add_json("/checkpoints", {"iteration": int(it), "path": str(model_path)})
        self.flush()

    def flush(self) -> None:
        """Write everything so far to disk (called once per iteration)."""
        if not self._closed:
            with named_write_errors(self.path, "the MCAP log"):
                self._writer.flush()
                self._file.flush()

    def stop(self) -> None:
        """Write the footer and close the file."""
        if not self._closed:
            self._closed = True
            with named_write_errors(self.path, "the MCAP log"):  # closing flushes too: a full disk shows here
                try:
                    self._writer.finish()
                finally:
                    self._file.close()


def _complete_messages(path: str | Path, read: Callable[[object], object]) -> Iterator[tuple[str, object]]:
    """(topic, ``read(message)``) of one MCAP file in file order.

    It ends where a file cut off mid-record (a crash) or a record that does not read ends: what was complete is kept.
    """
    with open(path, "rb") as f:
        reader = NonSeekingReader(f)
        try:
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                yield channel.topic, read(message)
        except (McapError, EOFError, ValueError, struct.error):
            return


def read_messages(path: str | Path) -> list[tuple[str, dict]]:
    """All (topic, payload) pairs of one MCAP file, in file order, tolerating a missing footer."""
    return list(_complete_messages(path, lambda message: json.loads(message.data)))


def first_scalar_time(path: str | Path) -> float | None:
    """Wall time [s since the epoch] of the first scalar one MCAP log holds; ``None`` for a log without scalars.

    The first scalar is the run's first iteration, logged as it ended. A missing footer is tolerated, as
    :func:`read_messages` tolerates it.
    """
    scalars = (t for topic, t in _complete_messages(path, lambda m: m.log_time / 1e9) if topic.startswith("/scalars/"))
    return next(scalars, None)


def repack(src: str | Path, dst: str | Path, chunk_mib: int = 4) -> Path:
    """``src`` rewritten to ``dst`` in chunks of ``chunk_mib``: the same records in about half the bytes.

    Schemas, channels and messages (times and sequence numbers) are kept; the writer's per-iteration chunks, there
    for crash safety, each carry their own indexes and compress little. A missing footer is tolerated, as the
    readers tolerate it.
    """
    from mcap.writer import CompressionType

    from tacbpm.files import atomic_write

    dst = Path(dst)
    with open(src, "rb") as f, named_write_errors(dst, "the repacked MCAP log"):
        reader = NonSeekingReader(f)
        out = io.BytesIO()
        writer = Writer(out, chunk_size=chunk_mib << 20, compression=CompressionType.ZSTD)
        writer.start(profile="", library="tacbpm")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                if channel.id not in channels:
                    channels[channel.id] = writer.register_channel(
                        channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0), channel.metadata
                    )
                writer.add_message(
                    channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence
                )
        except (McapError, EOFError, ValueError, struct.error):
            pass  # a file cut off mid-record: what was complete, as read_messages keeps
        writer.finish()
        atomic_write(dst, out.getvalue())
    return dst


def read_scalars(path: str | Path) -> dict[str, dict[int, float]]:
    """Scalars of one MCAP file: tag -> {iteration: value}."""
    scalars: dict[str, dict[int, float]] = defaultdict(dict)
    for topic, payload in read_messages(path):
        if topic.startswith("/scalars/"):
            scalars[topic[len("/scalars/") :]][int(payload["iteration"])] = float(payload["value"])
    return dict(scalars)


def run_segments(run_dir: str | Path) -> list[Path]:
    """Log segments of a run folder in write order."""
    run_dir = Path(run_dir)
    segments = [run_dir / "log.mcap"] if (run_dir / "log.mcap").exists() else []
    k = 1
    while (run_dir / f"log.{k}.mcap").exists():
        segments.append(run_dir / f"log.{k}.mcap")
        k += 1
    return segments


def read_run_scalars(run_dir: str | Path) -> dict[str, dict[int, float]]:
    """Scalars of every segment of a run, merged (a resumed segment overrides repeated iterations)."""
    merged: dict[str, dict[int, float]] = defaultdict(dict)
    for segment in run_segments(run_dir):
        for tag, series in read_scalars(segment).items():
            merged[tag].update(series)
    return {tag: dict(sorted(series.items())) for tag, series in merged.items()}
