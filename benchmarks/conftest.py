"""Benchmarks run with ``make bench`` (pytest-benchmark); never part of ``make test``."""
