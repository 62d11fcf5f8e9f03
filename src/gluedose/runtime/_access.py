"""What the runtime shows and takes from people: views, targets, roles, write results.

The one vocabulary of the runtime's OPC UA server, the web HMI and the audit trail. A *target*
is the path of a value under ``Objects/Gluedose/`` in the runtime's OPC UA address space
(``Loops/flow/Setpoint``, ``Loops/core/Tuning/kc``, ``Alarms/flow/io_read/Acknowledge``,
``Station/Recipe/surface``): the server's node, the HMI's form and the audit row's ``target``
name a value the same way. Every write, from any of them, goes through one
:class:`RuntimeAccess` ``write`` (role check → validation → audit row → the loop block's
command inbox), so a check is written once.

Roles (each has the rights of the ones before it)
-------------------------------------------------
==========  =============================================================================
role        may write
==========  =============================================================================
viewer      nothing (reads everything)
operator    ``Setpoint``, ``Mode``, ``ManualValue``, alarm ``Acknowledge`` and ``Shelve``
engineer    + ``Tuning/<parameter>``, ``Limits/<name>``, ``Station/Recipe/<layer>``
admin       + users
==========  =============================================================================
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

ROLES = ("viewer", "operator", "engineer", "admin")

#: The least role that may write a loop's value (the last path element, or its folder).
LOOP_WRITE_ROLE = {"Setpoint": "operator", "Mode": "operator", "ManualValue": "operator",
                   "Tuning": "engineer", "Limits": "engineer"}
ALARM_WRITE_ROLE = {"Acknowledge": "operator", "Shelve": "operator", "Unshelve": "operator"}
STATION_WRITE_ROLE = {"Recipe": "engineer"}


def role_allows(role: str, needed: str) -> bool:
    """Whether ``role`` has the rights of ``needed`` (unknown roles have none).

    Examples
    --------
    >>> role_allows("engineer", "operator"), role_allows("viewer", "operator")
    (True, False)
    """
    return role in ROLES and needed in ROLES and ROLES.index(role) >= ROLES.index(needed)


@dataclass(frozen=True, slots=True)
class Principal:
    """Who writes: the user, their role, and where from (``opc.tcp 10.0.0.5:51234``, …)."""

    user: str
    role: str
    client: str


@dataclass(frozen=True, slots=True)
class LoopView:
    """One loop as a faceplate shows it, after the last period.

    ``signals``: the controller's named internal signals (``improved``: the selected model, …);
    ``tuning``: the parameters an engineer may change (name → value); ``limits``: ``sp_min``,
    ``sp_max``, ``u_min``, ``u_max`` [PV / output units].
    """

    name: str
    k: int
    t: float
    sp: float
    pv: float | None
    pv_raw: float | None
    cv: float
    cv_applied: float
    mode: str
    status: int
    latched: int
    manual_value: float
    kind: str
    pv_unit: str = ""
    cv_unit: str = ""
    limits: Mapping[str, float] = field(default_factory=dict)
    tuning: Mapping[str, float] = field(default_factory=dict)
    signals: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class WriteResult:
    """The outcome of one write attempt.

    ``code`` is the OPC UA status code name the server answers with (``Good``,
    ``BadUserAccessDenied``, ``BadOutOfRange``, ``BadTypeMismatch``, ``BadNodeIdUnknown``,
    ``BadInvalidArgument``); the HMI maps it to an HTTP status. ``message`` says why, in one line.
    """

    code: str
    message: str = ""
    old: str = ""
    new: str = ""

    @property
    def ok(self) -> bool:
        """The write was accepted."""
        return self.code == "Good"


class RuntimeAccess(Protocol):
    """What the OPC UA server and the HMI see of a running runtime (thread-safe)."""

    def loop_names(self) -> tuple[str, ...]:
        """The loops (``flow``; ``surface``, ``core``)."""

    def loop_view(self, name: str) -> LoopView:
        """One loop after its last period (KeyError for an unknown loop)."""

    def alarm_views(self) -> list[tuple[str, Any]]:
        """(area, :class:`~gluedose.blocks.AlarmView`) of every alarm, area = loop or station."""

    def write(self, who: Principal, target: str, value: Any) -> WriteResult:
        """Check the role, validate, audit and apply one write (never raises for bad input)."""
