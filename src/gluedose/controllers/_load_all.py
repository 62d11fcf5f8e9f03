"""Import every module that registers a controller kind (one line per module)."""

from gluedose.controllers import _adrc, _constant, _improved, _paper_compound, _pid, _smc, _smith  # noqa: F401
