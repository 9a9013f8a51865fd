"""Evaluation protocol, the paper's tables and plots."""
