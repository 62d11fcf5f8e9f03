"""Experiments built on the engines: benchmark, reproduce, sweep, robustness."""
