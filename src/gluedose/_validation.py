"""Checks shared by configs and signal paths; each names the value it rejects."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from gluedose.errors import ConfigError, InvalidSignalError


def finite_param(name: str, value: Any) -> float:
    """Return ``value`` as a float or raise ConfigError if it is not a finite real number.

    Any real number is one (``int``, ``float``, numpy's integer and floating scalars); a boolean
    is not.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return v


def positive_param(name: str, value: Any) -> float:
    """Return ``value`` as a float or raise ConfigError unless it is finite and > 0."""
    v = finite_param(name, value)
    if not v > 0:
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")
    return v


def nonnegative_param(name: str, value: Any) -> float:
    """Return ``value`` as a float or raise ConfigError unless it is finite and >= 0."""
    v = finite_param(name, value)
    if not v >= 0:
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def finite_signal(name: str, value: Any) -> float:
    """Return a signal sample as a float or raise InvalidSignalError if it is not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidSignalError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise InvalidSignalError(f"{name} must be a finite number, got {value!r}")
    return v
