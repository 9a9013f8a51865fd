"""MCAP logging of training runs."""

from tacbpm.logging.mcap_log import (
    McapLogWriter,
    first_scalar_time,
    read_messages,
    read_run_scalars,
    read_scalars,
    run_segments,
)

__all__ = ["McapLogWriter", "first_scalar_time", "read_messages", "read_run_scalars", "read_scalars", "run_segments"]
