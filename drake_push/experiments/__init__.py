"""Experiments: whole systems, trials, metrics and plots."""
