"""The pump's health from the loop itself (estimator, alarms, the trend ``gluedose health``)."""

from gluedose.health._estimator import (
    PARAMETERS,
    HealthConfig,
    HealthEstimate,
    HealthEstimator,
)
from gluedose.health._report import (
    HealthAlarm,
    HealthHistory,
    health_history,
    parse_health_text,
    trend_table,
)

__all__ = [
    "PARAMETERS",
    "HealthAlarm",
    "HealthConfig",
    "HealthEstimate",
    "HealthEstimator",
    "HealthHistory",
    "health_history",
    "parse_health_text",
    "trend_table",
]
