import os
import sys
from pathlib import Path

from hypothesis import settings

# the process helpers of the runtime tests (started and stopped by pid), for every folder;
# appended, not prepended: each folder's own conftest.py must be found first
sys.path.append(str(Path(__file__).resolve().parent / "runtime"))

from runtime_io_helpers import procs  # noqa: F401  (fixture)

settings.register_profile("ci", derandomize=True, database=None, deadline=None, max_examples=60)
settings.register_profile("dev", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))
