"""Login sessions of the HMI: server-side, random, expiring, each with its CSRF token.

A session is a random 256-bit token (:func:`secrets.token_urlsafe`) in a cookie the browser
sends back (``HttpOnly``: page scripts cannot read it; ``SameSite=Strict``: no other site's page
can make the browser send it). The server keeps the session (who, role, when), so a logout or an
expiry ends it at once — nothing about the user lives in the cookie itself. Every write also
carries the session's CSRF token in a request header (``X-CSRF-Token``), which a page of
another origin cannot read or set: a forged request without it is refused even if a browser
sends the cookie. Tokens are compared in constant time.

Pure and synchronous: the clock is injected, the store is a dict; the web layer only calls it.
"""

from __future__ import annotations

import hmac
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from gluedose.runtime._access import Principal

#: Name of the session cookie.
COOKIE = "gluedose_session"
#: Header carrying the CSRF token of the session on every write.
CSRF_HEADER = "x-csrf-token"
#: Sessions end after this long without a request [s] (a shift's break; the page re-logs in).
IDLE_TIMEOUT = 8 * 3600.0
#: Sessions end this long after the login at the latest [s] (one shift plus hand-over).
ABSOLUTE_TIMEOUT = 12 * 3600.0


@dataclass(slots=True)
class Session:
    """One logged-in browser."""

    token: str
    csrf: str
    principal: Principal
    created: float
    seen: float


class SessionStore:
    """Sessions by token, with idle and absolute expiry (thread-safe).

    Parameters
    ----------
    clock : callable, optional
        Time [s] (default :func:`time.monotonic`).
    idle_timeout, absolute_timeout : float, optional
        Expiry without a request and after the login [s], > 0.
    max_sessions : int, optional
        Bound on live sessions; the least recently seen one is ended for a new login.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic, *,
                 idle_timeout: float = IDLE_TIMEOUT, absolute_timeout: float = ABSOLUTE_TIMEOUT,
                 max_sessions: int = 256) -> None:
        if not (idle_timeout > 0 and absolute_timeout > 0 and max_sessions >= 1):
            raise ValueError("session timeouts must be > 0 and max_sessions >= 1")
        self._clock = clock
        self.idle_timeout = float(idle_timeout)
        self.absolute_timeout = float(absolute_timeout)
        self.max_sessions = int(max_sessions)
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()

    def create(self, principal: Principal) -> Session:
        """Start a session for ``principal`` (after a successful login)."""
        now = self._clock()
        s = Session(secrets.token_urlsafe(32), secrets.token_urlsafe(32), principal, now, now)
        with self._lock:
            self._expire(now)
            while len(self._sessions) >= self.max_sessions:
                oldest = min(self._sessions.values(), key=lambda x: x.seen)
                del self._sessions[oldest.token]
            self._sessions[s.token] = s
        return s

    def get(self, token: str | None) -> Session | None:
        """The live session of ``token`` (its idle timer restarts), or None."""
        if not token:
            return None
        now = self._clock()
        with self._lock:
            s = self._sessions.get(token)
            if s is None:
                return None
            if self._expired(s, now):
                del self._sessions[token]
                return None
            s.seen = now
            return s

    def end(self, token: str | None) -> None:
        """Log out (nothing if there is no such session)."""
        if token:
            with self._lock:
                self._sessions.pop(token, None)

    def end_user(self, user: str) -> int:
        """End every session of ``user`` (removed or demoted user); return how many."""
        with self._lock:
            gone = [t for t, s in self._sessions.items() if s.principal.user == user]
            for t in gone:
                del self._sessions[t]
        return len(gone)

    def __len__(self) -> int:
        with self._lock:
            self._expire(self._clock())
            return len(self._sessions)

    @staticmethod
    def csrf_ok(session: Session, presented: str | None) -> bool:
        """Whether ``presented`` is the session's CSRF token (constant-time compare)."""
        if not presented:
            return False
        return hmac.compare_digest(session.csrf.encode(), presented.encode())

    def _expired(self, s: Session, now: float) -> bool:
        return (now - s.seen > self.idle_timeout) or (now - s.created > self.absolute_timeout)

    def _expire(self, now: float) -> None:
        for t in [t for t, s in self._sessions.items() if self._expired(s, now)]:
            del self._sessions[t]
