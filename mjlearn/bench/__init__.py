"""Benchmark measurements: each function measures a figure beside its reference in the same run.

`scripts/bench.py` collects them into one table and one JSON. Figures are medians of repeats after a
warm-up, with their spread; nothing is copied from elsewhere.
"""
