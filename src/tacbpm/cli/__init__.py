"""Command-line tools: tacbpm-train, tacbpm-distill, tacbpm-play, tacbpm-eval."""

__all__: list[str] = []
