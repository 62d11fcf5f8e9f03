"""Import every module that registers a controller kind (one line per module)."""

from gluedose.controllers import _constant, _pid, _smith  # noqa: F401
