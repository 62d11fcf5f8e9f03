"""Exceptions raised by gluedose.

Every error a user can cause (bad scenario file, bad CLI flag, bad sensor value) is a
:class:`GluedoseError`; the command line prints its message on one line and exits with status 2.
Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations


class GluedoseError(Exception):
    """Base class of every user-facing gluedose error."""


class ConfigError(GluedoseError, ValueError):
    """A configuration value (scenario key, parameter, CLI flag) is invalid."""


class InvalidSignalError(GluedoseError, ValueError):
    """A signal sample (measurement, setpoint, applied input) is not a finite number."""


class MissingDependency(GluedoseError, ImportError):
    """An optional back end is not installed; the message says what to install."""
