"""The pump's health from the loop itself (estimator, alarms, the trend ``gluedose health``)."""

from gluedose.health._estimator import (
    PARAMETERS,
    HealthConfig,
    HealthEstimate,
    HealthEstimator,
)

__all__ = ["PARAMETERS", "HealthConfig", "HealthEstimate", "HealthEstimator"]
