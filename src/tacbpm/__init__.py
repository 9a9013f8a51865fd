"""tacbpm."""
