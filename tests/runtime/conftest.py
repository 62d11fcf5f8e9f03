"""Fixtures of the runtime tests (helpers in runtime_io_helpers.py)."""

from runtime_io_helpers import procs  # noqa: F401  (fixture)
