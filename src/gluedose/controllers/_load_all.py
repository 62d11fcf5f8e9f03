"""Import every module that registers a controller kind (one line per module)."""

from gluedose.controllers import _constant, _paper_compound, _pid, _smith  # noqa: F401
