"""The HMI's ASGI application (Starlette): pages, the JSON API, the websocket push.

Routes
------
==========================  ======  ==========  ==============================================
path                        method  least role  what
==========================  ======  ==========  ==============================================
``/login``                  GET     (none)      the login page
``/api/login``              POST    (none)      JSON ``{user, password}`` → session cookie
``/api/logout``             POST    viewer      end the session (CSRF)
``/api/me``                 GET     viewer      user, role, CSRF token, what the role may do
``/``                       GET     viewer      the operator screen (faceplates, trend, alarms,
                                                station mimic); ``/login`` without a session
``/recipes``                GET     engineer    the recipe editor page (403 below engineer)
``/audit``                  GET     admin       the audit log page (403 below admin)
``/api/loops``              GET     viewer      every loop's :class:`LoopView`
``/api/alarms``             GET     viewer      every alarm's :class:`AlarmView`, by area
``/api/station``            GET     viewer      the :class:`StationView` (null: no station)
``/api/history``            GET     viewer      a trend window (``loop``, ``t0``, ``t1``,
                                                ``columns``), decimated by the server
``/api/history.csv``        GET     viewer      the window's raw samples as CSV
``/api/write``              POST    viewer*     JSON ``{target, value}`` →
                                                :meth:`RuntimeAccess.write` (CSRF)
``/api/recipe/preview``     POST    engineer    validate a proposed recipe, return the diff
``/api/audit``              GET     admin       the newest audit rows
``/ws``                     WS      viewer      pushes samples, views, alarms, station
==========================  ======  ==========  ==============================================

\\* every write goes to :meth:`RuntimeAccess.write`, which checks the role for the target,
validates the value, writes the audit row (accepted or refused) and posts the command — the HMI
adds no rule of its own and maps the :class:`WriteResult` code to an HTTP status (403 for
``BadUserAccessDenied``). The pages an engineer or admin uses are refused to lower roles by the
server (not only hidden), by :func:`role_allows` on the same role table.

Security: the session cookie is ``HttpOnly`` and ``SameSite=Strict``; every POST needs the
session's CSRF token in ``X-CSRF-Token`` and a same-origin ``Origin`` header when the browser
sends one; the websocket needs the cookie and a same-origin ``Origin``. Responses carry a
Content-Security-Policy allowing this origin only (no inline script, no file from elsewhere),
``frame-ancestors 'none'``, ``nosniff`` and ``no-store`` on the API.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import sqlite3
import tempfile
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

from starlette.applications import Starlette
from starlette.background import BackgroundTask
from starlette.requests import HTTPConnection, Request
from starlette.responses import FileResponse, JSONResponse, RedirectResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send
from starlette.websockets import WebSocket, WebSocketDisconnect

from gluedose.blocks import BIT_NAMES, bit_names
from gluedose.errors import ConfigError
from gluedose.hmi._bus import ROW_FIELDS, Sample, SampleBus
from gluedose.hmi._history import MAX_COLUMNS, HistoryReader
from gluedose.hmi._sessions import COOKIE, CSRF_HEADER, Session, SessionStore
from gluedose.hmi._station import StationSource, parse_recipe, recipe_diff
from gluedose.runtime._access import (
    ALARM_WRITE_ROLE,
    LOOP_WRITE_ROLE,
    ROLES,
    STATION_WRITE_ROLE,
    LoopView,
    Principal,
    RuntimeAccess,
    role_allows,
)

log = logging.getLogger(__name__)

#: HTTP status of each :class:`WriteResult` code (anything else: 400).
WRITE_HTTP_STATUS = {"Good": 200, "BadUserAccessDenied": 403, "BadNodeIdUnknown": 404,
                     "BadOutOfRange": 422, "BadTypeMismatch": 422, "BadInvalidArgument": 422}
#: Least role of each page and admin API (the write targets' roles live in runtime._access).
RECIPE_EDITOR_ROLE = STATION_WRITE_ROLE["Recipe"]
AUDIT_ROLE = "admin"
#: Seconds between pushes of the slower parts (loop views, alarms, station).
VIEW_PERIOD = 0.5
#: Seconds between two refreshes of the historian reader's summaries.
REFRESH_PERIOD = 5.0
STATION_PERIOD = 1.0
#: Least time between two sample pushes to one browser [s] (samples arriving meanwhile are
#: sent together; at 10 Hz every sample is sent on its own).
MIN_PUSH_INTERVAL = 0.03
#: Messages kept for one slow browser; older ones are dropped (and counted).
CLIENT_QUEUE = 64
#: Largest request body the API reads [bytes].
MAX_BODY = 16_384

CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
       "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'")


class AuthResult(Protocol):
    """What a login attempt gives (``gluedose.security.AuthResult``)."""

    @property
    def ok(self) -> bool:
        """Accepted."""

    @property
    def role(self) -> str:
        """The user's role when accepted."""

    @property
    def delay_s(self) -> float:
        """How long to wait before answering a refusal [s]."""


class Authenticator(Protocol):
    """The runtime's users (``gluedose.security.UserStore``)."""

    def authenticate(self, name: str, password: str, client: str, now: float) -> AuthResult:
        """Check one login at ``now`` (a monotonic clock [s])."""


def _static_dir() -> Path:
    return Path(str(resources.files("gluedose.hmi") / "static"))


def _json_number(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def loop_view_json(v: LoopView) -> dict[str, Any]:
    """A :class:`LoopView` as JSON, with its status bits decoded into words."""
    d = {k: _json_number(x) for k, x in asdict(v).items()
         if k not in ("limits", "tuning", "signals")}
    for k in ("limits", "tuning", "signals"):  # numbers as numbers, anything else as text
        d[k] = {str(n): _json_number(float(x)) if isinstance(x, int | float) else str(x)
                for n, x in getattr(v, k).items()}
    d["status_names"] = bit_names(v.status)
    d["latched_names"] = bit_names(v.latched)
    return d


def alarm_json(area: str, a: Any) -> dict[str, Any]:
    """An :class:`~gluedose.blocks.AlarmView` as JSON, with its area and write targets."""
    d = {k: _json_number(x) for k, x in asdict(a).items()}
    d["area"] = area
    d["target"] = f"Alarms/{area}/{a.id}"
    return d


def rights(role: str) -> dict[str, bool]:
    """What ``role`` may do on the page (to show or hide controls; the server still checks)."""
    return {
        "operate": role_allows(role, LOOP_WRITE_ROLE["Setpoint"]),
        "acknowledge": role_allows(role, ALARM_WRITE_ROLE["Acknowledge"]),
        "tune": role_allows(role, LOOP_WRITE_ROLE["Tuning"]),
        "recipes": role_allows(role, RECIPE_EDITOR_ROLE),
        "audit": role_allows(role, AUDIT_ROLE),
    }


class SecurityHeaders:
    """ASGI middleware adding the CSP and the other response headers (module docstring)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        api = scope["path"].startswith("/api/") or scope["path"] in ("/", "/recipes", "/audit")

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                headers += [(b"content-security-policy", CSP.encode()),
                            (b"x-content-type-options", b"nosniff"),
                            (b"x-frame-options", b"DENY"),
                            (b"referrer-policy", b"no-referrer")]
                if api:
                    headers.append((b"cache-control", b"no-store"))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_with_headers)


@dataclass(slots=True, eq=False)
class _Client:
    """One websocket: its session and its bounded outgoing queue."""

    ws: WebSocket
    session: Session
    queue: list[str] = field(default_factory=list)
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    dropped: int = 0

    def put(self, text: str) -> None:
        if len(self.queue) >= CLIENT_QUEUE:
            del self.queue[0]
            self.dropped += 1
        self.queue.append(text)
        self.ready.set()


class Hub:
    """Fan-out of the runtime's samples and views to every connected browser.

    Runs on the HMI's event loop only: woken by the :class:`SampleBus`, it drains the samples,
    encodes one message per loop once, and queues it for each browser (each has its own bounded
    queue and sender, so a slow browser delays no one else).
    """

    def __init__(self, access: RuntimeAccess, bus: SampleBus,
                 station: StationSource | None, history: HistoryReader | None = None) -> None:
        self.access = access
        self.history = history
        self.bus = bus
        self.station = station
        self.clients: set[_Client] = set()
        self._last_push = 0.0
        self._flush_scheduled = False
        self._alarms_text = ""
        self._station_text = ""
        self.latest: dict[str, Sample] = {}
        self._tasks: list[asyncio.Task[None]] = []

    # -- lifecycle (on the HMI loop) -----------------------------------------------------------
    def start(self) -> None:
        loop = asyncio.get_running_loop()
        self.bus.attach(loop, self._wake)
        self._tasks.append(loop.create_task(self._periodic()))

    async def stop(self) -> None:
        self.bus.detach()
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self._tasks.clear()

    # -- samples ------------------------------------------------------------------------------
    def _wake(self) -> None:
        if self._flush_scheduled:
            return
        wait = self._last_push + MIN_PUSH_INTERVAL - time.monotonic()
        if wait > 0:
            self._flush_scheduled = True
            asyncio.get_running_loop().call_later(wait, self._flush)
        else:
            self._flush()

    def _flush(self) -> None:
        self._flush_scheduled = False
        self._last_push = time.monotonic()
        samples = self.bus.drain()
        if not samples:
            return
        by_loop: dict[str, list[list[Any]]] = {}
        for s in samples:
            by_loop.setdefault(s.loop, []).append(s.row())
            self.latest[s.loop] = s
        for name, rows in by_loop.items():
            self.broadcast(json.dumps({"type": "samples", "loop": name, "rows": rows},
                                      separators=(",", ":")))

    def broadcast(self, text: str) -> None:
        for c in self.clients:
            c.put(text)

    # -- slower views -------------------------------------------------------------------------
    def views_message(self) -> str:
        views = []
        for name in self.access.loop_names():
            with contextlib.suppress(KeyError):
                views.append(loop_view_json(self.access.loop_view(name)))
        return json.dumps({"type": "views", "loops": views}, separators=(",", ":"))

    def alarms_message(self) -> str:
        alarms = [alarm_json(area, a) for area, a in self.access.alarm_views()]
        return json.dumps({"type": "alarms", "alarms": alarms}, separators=(",", ":"))

    def station_message(self) -> str:
        sv = self.station.station_view() if self.station is not None else None
        return json.dumps({"type": "station", "station": None if sv is None else sv.as_json()},
                          separators=(",", ":"))

    async def _periodic(self) -> None:
        n = 0
        every = max(1, round(STATION_PERIOD / VIEW_PERIOD))
        refresh_every = max(1, round(REFRESH_PERIOD / VIEW_PERIOD))
        while True:
            await asyncio.sleep(VIEW_PERIOD)
            if self.history is not None and n % refresh_every == 0:
                try:  # keep the trend's summaries current (a thread: SQLite blocks)
                    await asyncio.to_thread(self.history.refresh)
                except (ConfigError, sqlite3.Error) as exc:  # no historian file yet
                    log.debug("HMI: history refresh: %s", exc)
            if not self.clients:
                n += 1
                continue
            try:
                self.broadcast(self.views_message())
                text = self.alarms_message()
                if text != self._alarms_text:
                    self._alarms_text = text
                    self.broadcast(text)
                if n % every == 0:
                    text = self.station_message()
                    if text != self._station_text:
                        self._station_text = text
                        self.broadcast(text)
            except Exception:  # the runtime's view failed: keep serving, say so once a period
                log.exception("HMI: reading the runtime's views failed")
            n += 1

    def new_client_state(self, c: _Client) -> None:
        """Queue the full state for a browser that just connected."""
        c.put(self.views_message())
        c.put(self.alarms_message())
        c.put(self.station_message())


def _client_address(conn: HTTPConnection) -> str:
    c = conn.client
    return f"hmi {c.host}:{c.port}" if c is not None else "hmi"


def _same_origin(conn: HTTPConnection) -> bool:
    """True when the request's ``Origin`` (if any) is this server's own."""
    origin = conn.headers.get("origin")
    if origin is None:
        return True  # not sent by a browser for same-origin GETs; POSTs from pages send it
    host = conn.headers.get("host", "")
    return origin in (f"http://{host}", f"https://{host}")


def create_app(access: RuntimeAccess, history: HistoryReader, users: Authenticator, *,
               bus: SampleBus, station: StationSource | None = None,
               sessions: SessionStore | None = None,
               audit_rows: Callable[[int], list[dict[str, Any]]] | None = None,
               on_started: Callable[[], None] | None = None) -> Starlette:
    """The HMI application.

    Parameters
    ----------
    access : RuntimeAccess
        The running runtime (views, alarms, the one write path).
    history : HistoryReader
        The historian, for the trend's zoom and pan and the CSV export.
    users : Authenticator
        The runtime's users (``gluedose.security.UserStore``).
    bus : SampleBus
        Where the runtime publishes each period.
    station : StationSource, optional
        The mixing station (None: the mimic says there is none).
    sessions : SessionStore, optional
        Login sessions (default: a new store).
    audit_rows : callable, optional
        ``audit_rows(limit)`` → the newest audit rows as dicts (the admin's audit view).
    on_started : callable, optional
        Called on the HMI's loop once the app has started (the server's readiness signal).
    """
    store = sessions or SessionStore()
    hub = Hub(access, bus, station, history)
    static = _static_dir()

    def session_of(conn: HTTPConnection) -> Session | None:
        return store.get(conn.cookies.get(COOKIE))

    def deny(status: int, message: str) -> JSONResponse:
        return JSONResponse({"ok": False, "error": message}, status_code=status)

    async def read_json(request: Request) -> Any:
        body = await request.body()
        if len(body) > MAX_BODY:
            raise ConfigError(f"request body over {MAX_BODY} bytes")
        try:
            return json.loads(body or b"null")
        except json.JSONDecodeError as exc:
            raise ConfigError(f"request body is not JSON: {exc.msg}") from None

    Handler = Callable[[Request, Session], Awaitable[Response]]

    def api(least: str, *, write: bool = False) -> Callable[[Handler], Callable[
            [Request], Awaitable[Response]]]:
        """Wrap a handler: session, role (``least``), CSRF + origin for writes."""

        def wrap(fn: Handler) -> Callable[[Request], Awaitable[Response]]:
            async def endpoint(request: Request) -> Response:
                s = session_of(request)
                if s is None:
                    return deny(401, "not logged in")
                if write and not (_same_origin(request)
                                  and store.csrf_ok(s, request.headers.get(CSRF_HEADER))):
                    return deny(403, "missing or wrong CSRF token")
                if not role_allows(s.principal.role, least):
                    return deny(403, f"needs role {least}; you are {s.principal.role}")
                try:
                    return await fn(request, s)
                except ConfigError as exc:
                    return deny(422, str(exc))
            return endpoint
        return wrap

    def page(name: str, least: str) -> Callable[[Request], Awaitable[Response]]:
        async def endpoint(request: Request) -> Response:
            s = session_of(request)
            if s is None:
                return RedirectResponse("/login", status_code=303)
            if not role_allows(s.principal.role, least):
                return Response(f"403: this page needs role {least}; you are "
                                f"{s.principal.role}\n", status_code=403,
                                media_type="text/plain")
            return FileResponse(static / name, media_type="text/html")
        return endpoint

    async def login_page(request: Request) -> Response:
        return FileResponse(static / "login.html", media_type="text/html")

    async def login(request: Request) -> Response:
        if not _same_origin(request):
            return deny(403, "cross-origin login refused")
        try:
            doc = await read_json(request)
        except ConfigError as exc:
            return deny(400, str(exc))
        if not (isinstance(doc, dict) and isinstance(doc.get("user"), str)
                and isinstance(doc.get("password"), str)):
            return deny(400, "expected JSON {\"user\": ..., \"password\": ...}")
        client = _client_address(request)
        # scrypt costs tens of ms of CPU: off the HMI's loop (and never on the control loop)
        res = await asyncio.to_thread(users.authenticate, doc["user"], doc["password"], client,
                                      time.monotonic())
        if not res.ok or res.role not in ROLES:
            delay = float(getattr(res, "delay_s", 0.0) or 0.0)
            if delay > 0:  # the users store's throttle of refusals
                await asyncio.sleep(min(delay, 30.0))
            # the reason (unknown user, bad password, locked) is logged by the store, never
            # told to the client
            return deny(401, "wrong user or password, or locked after repeated failures")
        s = store.create(Principal(doc["user"], str(res.role), client))
        log.info("HMI login: %s (%s) from %s", doc["user"], res.role, client)
        resp = JSONResponse({"ok": True, "user": doc["user"], "role": res.role, "csrf": s.csrf})
        resp.set_cookie(COOKIE, s.token, httponly=True, samesite="strict", path="/",
                        secure=request.url.scheme == "https")
        return resp

    @api("viewer", write=True)
    async def logout(request: Request, s: Session) -> Response:
        store.end(s.token)
        resp = JSONResponse({"ok": True})
        resp.delete_cookie(COOKIE, path="/", httponly=True, samesite="strict")
        return resp

    @api("viewer")
    async def me(request: Request, s: Session) -> Response:
        p = s.principal
        return JSONResponse({"user": p.user, "role": p.role, "csrf": s.csrf,
                             "rights": rights(p.role), "fields": list(ROW_FIELDS),
                             "bits": {str(int(b)): n for b, n in BIT_NAMES.items()}})

    @api("viewer")
    async def loops(request: Request, s: Session) -> Response:
        return Response(hub.views_message(), media_type="application/json")

    @api("viewer")
    async def alarms(request: Request, s: Session) -> Response:
        return Response(hub.alarms_message(), media_type="application/json")

    @api("viewer")
    async def station_api(request: Request, s: Session) -> Response:
        return Response(hub.station_message(), media_type="application/json")

    def window_args(request: Request) -> tuple[str, float, float]:
        q = request.query_params
        loop = q.get("loop", "")
        if loop not in access.loop_names():
            raise ConfigError(f"loop: expected one of {list(access.loop_names())}, got {loop!r}")
        try:
            t0, t1 = float(q.get("t0", "")), float(q.get("t1", ""))
        except ValueError:
            raise ConfigError("t0 and t1 must be numbers [s]") from None
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 >= t0):
            raise ConfigError(f"need finite t0 <= t1 [s], got {t0!r}, {t1!r}")
        return loop, t0, t1

    @api("viewer")
    async def history_api(request: Request, s: Session) -> Response:
        loop, t0, t1 = window_args(request)
        try:
            columns = int(request.query_params.get("columns", "1000"))
        except ValueError:
            raise ConfigError("columns must be an integer") from None
        if not 1 <= columns <= MAX_COLUMNS:
            raise ConfigError(f"columns must be in 1..{MAX_COLUMNS}, got {columns}")
        w = await asyncio.to_thread(history.window, loop, t0, t1, columns)
        return Response(json.dumps(w.as_json(), separators=(",", ":")),
                        media_type="application/json")

    @api("viewer")
    async def history_csv(request: Request, s: Session) -> Response:
        loop, t0, t1 = window_args(request)
        tmp = tempfile.NamedTemporaryFile(prefix="gluedose-hmi-", suffix=".csv", delete=False)
        tmp.close()
        path = Path(tmp.name)
        try:
            await asyncio.to_thread(history.export_csv, loop, t0, t1, path)
        except BaseException:
            path.unlink(missing_ok=True)
            raise
        name = f"{loop}-{t0:.1f}-{t1:.1f}.csv"
        return FileResponse(path, media_type="text/csv", filename=name,
                            background=BackgroundTask(path.unlink, missing_ok=True))

    @api("viewer", write=True)
    async def write(request: Request, s: Session) -> Response:
        doc = await read_json(request)
        if not (isinstance(doc, dict) and isinstance(doc.get("target"), str)
                and "value" in doc):
            raise ConfigError("expected JSON {\"target\": ..., \"value\": ...}")
        res = await asyncio.to_thread(access.write, s.principal, doc["target"], doc["value"])
        return JSONResponse({"ok": res.ok, "code": res.code, "message": res.message,
                             "old": res.old, "new": res.new},
                            status_code=WRITE_HTTP_STATUS.get(res.code, 400))

    @api(RECIPE_EDITOR_ROLE, write=True)
    async def recipe_preview(request: Request, s: Session) -> Response:
        doc = await read_json(request)
        if not (isinstance(doc, dict) and isinstance(doc.get("layer"), str)):
            raise ConfigError("expected JSON {\"layer\": ..., \"shares\": {...}}")
        layer = doc["layer"]
        sv = station.station_view() if station is not None else None
        cases = {c.layer: c for c in sv.cases} if sv is not None else {}
        if layer not in cases:
            raise ConfigError(f"layer: expected one of {sorted(cases)}, got {layer!r}")
        recipe = parse_recipe(doc.get("shares"), f"recipe for {layer}")
        return JSONResponse({"ok": True, "layer": layer, "target": f"Station/Recipe/{layer}",
                             "shares": recipe.as_dict(),
                             "diff": recipe_diff(cases[layer].recipe, recipe)})

    @api(AUDIT_ROLE)
    async def audit_api(request: Request, s: Session) -> Response:
        try:
            limit = max(1, min(int(request.query_params.get("limit", "200")), 2000))
        except ValueError:
            raise ConfigError("limit must be an integer") from None
        rows = await asyncio.to_thread(audit_rows, limit) if audit_rows is not None else []
        return JSONResponse({"rows": rows})

    async def ws_endpoint(ws: WebSocket) -> None:
        s = session_of(ws)
        if s is None or not _same_origin(ws):
            await ws.close(code=4401 if s is None else 4403)
            return
        await ws.accept()
        c = _Client(ws, s)
        hub.clients.add(c)
        hub.new_client_state(c)

        async def sender() -> None:
            while True:
                await c.ready.wait()
                c.ready.clear()
                batch, c.queue = c.queue, []
                for text in batch:
                    await ws.send_text(text)

        task = asyncio.get_running_loop().create_task(sender())
        try:
            while True:
                msg = await ws.receive_text()
                if store.get(s.token) is None:  # logged out or expired meanwhile
                    await ws.close(code=4401)
                    break
                # the socket only pushes: writes go to POST /api/write (CSRF, role, audit)
                with contextlib.suppress(json.JSONDecodeError):
                    if json.loads(msg).get("type") == "ping":
                        c.put(json.dumps({"type": "pong", "t": time.time()}))
                        continue
                c.put(json.dumps({"type": "error", "error": "refused: this socket is "
                                  "read-only; writes go through POST /api/write"}))
        except WebSocketDisconnect:
            pass
        finally:
            hub.clients.discard(c)
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        hub.start()
        if on_started is not None:
            on_started()
        try:
            yield
        finally:
            await hub.stop()

    routes = [
        Route("/login", login_page),
        Route("/api/login", login, methods=["POST"]),
        Route("/api/logout", logout, methods=["POST"]),
        Route("/api/me", me),
        Route("/", page("index.html", "viewer")),
        Route("/recipes", page("recipes.html", RECIPE_EDITOR_ROLE)),
        Route("/audit", page("audit.html", AUDIT_ROLE)),
        Route("/api/loops", loops),
        Route("/api/alarms", alarms),
        Route("/api/station", station_api),
        Route("/api/history", history_api),
        Route("/api/history.csv", history_csv),
        Route("/api/write", write, methods=["POST"]),
        Route("/api/recipe/preview", recipe_preview, methods=["POST"]),
        Route("/api/audit", audit_api),
        WebSocketRoute("/ws", ws_endpoint),
        Mount("/static", StaticFiles(directory=static), name="static"),
    ]
    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.hub = hub
    app.state.sessions = store
    app.add_middleware(SecurityHeaders)
    return app
