"""The repository's tools, run from its root (``python tools/<tool>.py`` or ``python -m tools.<tool>``)."""
