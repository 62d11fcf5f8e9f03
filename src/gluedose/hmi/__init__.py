"""The web HMI: faceplates, live trend, alarm list and station mimic in the runtime's process.

``gluedose run --hmi HOST:PORT --users FILE`` serves it (the runtime builds an
:class:`HmiServer` and calls :meth:`HmiServer.publish` after each period). Starlette + uvicorn on
a thread and event loop of their own; pages and scripts are files of this package (uPlot
vendored under ``static/vendor/uplot``), so nothing is loaded from the internet. Needs the
``hmi`` extra: ``pip install 'gluedose[hmi]'``.

Layers: :mod:`~gluedose.hmi._bus` (the runtime → HMI queue), :mod:`~gluedose.hmi._sessions`
(logins, CSRF), :mod:`~gluedose.hmi._history` (the one historian reader),
:mod:`~gluedose.hmi._station` (the mimic's view, recipe checks) are pure and import no web
library; :mod:`~gluedose.hmi._app` (Starlette) and :mod:`~gluedose.hmi._server` (uvicorn) are the
shell.
"""

from gluedose.hmi._bus import ROW_FIELDS, Sample, SampleBus
from gluedose.hmi._history import HistoryReader, SqliteHistory, Window
from gluedose.hmi._server import HmiServer, parse_hmi_address
from gluedose.hmi._sessions import SessionStore
from gluedose.hmi._station import (
    BarrelView,
    CaseView,
    StationSource,
    StationView,
    TankView,
    parse_recipe,
    recipe_diff,
)

__all__ = [
    "ROW_FIELDS",
    "BarrelView",
    "CaseView",
    "HistoryReader",
    "HmiServer",
    "Sample",
    "SampleBus",
    "SessionStore",
    "SqliteHistory",
    "StationSource",
    "StationView",
    "TankView",
    "Window",
    "parse_hmi_address",
    "parse_recipe",
    "recipe_diff",
]
