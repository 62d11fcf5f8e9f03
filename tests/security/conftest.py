"""Fixtures of the security tests: the runtime tests' process fixture (stopped by pid)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "runtime"))

from runtime_io_helpers import procs  # noqa: F401  (fixture)
