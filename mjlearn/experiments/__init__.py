"""Experiments built from the whole stack: data, models, control, comparisons and sweeps."""
