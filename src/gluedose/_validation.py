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


def count_param(name: str, value: Any, minimum: int = 0) -> int:
    """Return ``value`` or raise ConfigError unless it is an integer >= ``minimum`` (not a bool)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral) \
            or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def limit_param(name: str, value: Any) -> float:
    """Return ``value`` as a float or raise ConfigError unless it is a number or ±inf (not NaN)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real) \
            or math.isnan(value):
        raise ConfigError(f"{name} must be a number (±inf: no limit), got {value!r}")
    return float(value)


def limits_param(lo_name: str, lo: Any, hi_name: str, hi: Any) -> tuple[float, float]:
    """Return (lo, hi) as floats or raise ConfigError unless both are limits and lo < hi."""
    a, b = limit_param(lo_name, lo), limit_param(hi_name, hi)
    if not a < b:
        raise ConfigError(f"{lo_name} ({a!r}) must be less than {hi_name} ({b!r})")
    return a, b


def rate_limit_param(name: str, value: Any) -> float:
    """Return ``value`` as a float or raise ConfigError unless it is > 0 (inf: no limit)."""
    if not limit_param(name, value) > 0:
        raise ConfigError(f"{name} must be > 0 (inf: no limit), got {value!r}")
    return float(value)


def bool_param(name: str, value: Any) -> bool:
    """Return ``value`` or raise ConfigError unless it is a boolean."""
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    return value


def choice_param(name: str, value: Any, options: tuple[str, ...]) -> str:
    """Return ``value`` or raise ConfigError unless it is one of ``options``."""
    if value not in options:
        raise ConfigError(f"{name} must be one of {list(options)}, got {value!r}")
    return str(value)
