"""The users file and logins: names, roles, scrypt hashes; delays and lockout on failures.

The file (TOML, written by ``gluedose users add|remove``; mode 0600, replaced atomically)::

    [[user]]
    name = "alice"
    role = "operator"
    scrypt = "16384$8$5$<salt b64>$<hash b64>"

Roles are those of :data:`gluedose.runtime._access.ROLES` (viewer < operator < engineer <
admin). A login (:meth:`UserStore.authenticate`) is refused the same way whether the name is
unknown, the password wrong or the user locked: the caller learns only ``ok``; ``reason`` is
for the log. Rules:

* an unknown name costs one scrypt derivation too (the parameters of the store's first user),
  so the answer's timing does not tell which names exist;
* after a failure the caller waits :attr:`AuthResult.delay_s` before answering (0.5 s, doubled
  for each failure in a row, at most 4 s; an async server sleeps without blocking);
* 5 failures in a row (each within 15 minutes of the previous one) lock the name for 5 minutes
  (logged); while locked every attempt is refused without a derivation, a success resets the
  count. Unknown names are counted the same way, so a lockout does not reveal them either;
* no password is ever logged; an unknown name is not logged either (people type their
  password into the name field).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import stat
import tempfile
import threading
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from gluedose.errors import ConfigError
from gluedose.runtime._access import ROLES
from gluedose.security._passwords import (
    SCRYPT_N,
    SCRYPT_P,
    SCRYPT_R,
    ScryptHash,
    hash_password,
    verify_password,
)

log = logging.getLogger(__name__)

NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}")
LOCK_AFTER = 5  # failures in a row
LOCK_S = 300.0  # [s]
FAILURE_WINDOW_S = 900.0  # [s] a failure older than this before the next does not count
DELAY_FIRST_S = 0.5  # [s]
DELAY_MAX_S = 4.0  # [s]
MAX_TRACKED = 10_000  # names with failure state kept in memory (oldest dropped first)


def check_name(name: str, where: str = "user name") -> str:
    """``name`` if it is a valid user name (1–64 of ``A-Z a-z 0-9 _ . @ -``); ConfigError."""
    if not isinstance(name, str) or NAME_RE.fullmatch(name) is None:
        raise ConfigError(f"{where} must be 1-64 characters of A-Z a-z 0-9 _ . @ - (starting "
                          f"with a letter or digit), got {name!r}")
    return name


def check_role(role: str, where: str = "role") -> str:
    """``role`` if it is one of :data:`ROLES`; ConfigError otherwise."""
    if role not in ROLES:
        raise ConfigError(f"{where} must be one of {list(ROLES)}, got {role!r}")
    return role


@dataclass(frozen=True, slots=True)
class UserRecord:
    """One user of the file: name, role and the scrypt hash string."""

    name: str
    role: str
    scrypt: str

    def __post_init__(self) -> None:
        check_name(self.name)
        check_role(self.role, f"user {self.name!r}: role")
        try:
            ScryptHash.parse(self.scrypt)
        except ValueError as exc:
            raise ConfigError(f"user {self.name!r}: scrypt: {exc}") from None

    def __repr__(self) -> str:  # never print a hash by accident
        return f"UserRecord(name={self.name!r}, role={self.role!r})"


@dataclass(frozen=True, slots=True)
class AuthResult:
    """The outcome of one login.

    ``ok``: accepted; ``role``: the user's role when accepted (``""`` otherwise); ``reason``:
    why, for the log (never shown to the client); ``delay_s``: how long the caller waits before
    answering a refusal [s]; ``locked_until``: when a lockout ends (the clock of ``now``).
    """

    ok: bool
    role: str = ""
    reason: str = ""
    delay_s: float = 0.0
    locked_until: float | None = None


@dataclass(slots=True)
class _Failures:
    count: int = 0
    last: float = 0.0
    locked_until: float | None = None


class UserStore:
    """The users of one file and the failed-login state (thread-safe).

    Parameters
    ----------
    users : iterable of UserRecord
        The users (names unique).
    source : str, optional
        Where they came from (messages only).
    """

    def __init__(self, users: Iterable[UserRecord], source: str = "users") -> None:
        self.source = source
        self._users: dict[str, UserRecord] = {}
        self._hashes: dict[str, ScryptHash] = {}
        for u in users:
            if u.name in self._users:
                raise ConfigError(f"{source}: user {u.name!r} is defined twice")
            self._users[u.name] = u
            self._hashes[u.name] = ScryptHash.parse(u.scrypt)
        first = next(iter(self._hashes.values()), None)
        # the unknown-name derivation: the same cost as a known user's, a key nobody matches
        self._dummy = ScryptHash(
            first.n if first else SCRYPT_N, first.r if first else SCRYPT_R,
            first.p if first else SCRYPT_P, os.urandom(16), os.urandom(32))
        self._lock = threading.Lock()
        self._failures: dict[str, _Failures] = {}

    def names(self) -> list[str]:
        """The user names, sorted."""
        return sorted(self._users)

    def users(self) -> list[tuple[str, str]]:
        """(name, role) of every user, sorted by name (never a hash)."""
        return [(n, self._users[n].role) for n in self.names()]

    def role(self, name: str) -> str | None:
        """The role of ``name`` (None: no such user)."""
        u = self._users.get(name)
        return None if u is None else u.role

    def records(self) -> list[UserRecord]:
        """The records, sorted by name (what the file holds)."""
        return [self._users[n] for n in self.names()]

    def __len__(self) -> int:
        return len(self._users)

    def authenticate(self, name: str, password: str, client: str, now: float) -> AuthResult:
        """Check one login (module docstring for the rules).

        Parameters
        ----------
        name : str
            The user name as given.
        password : str
            The password as given (never logged, never stored).
        client : str
            Where the login comes from (``opc.tcp 10.0.0.5:51234``), for the log.
        now : float
            The time [s] of a monotonic clock (injected: tests need no real waits).

        Returns
        -------
        AuthResult
        """
        name = name if isinstance(name, str) else ""
        known = name in self._users
        who = repr(name) if known else "an unknown name"
        key = name[:128]
        with self._lock:
            f = self._failures.get(key)
            if f is not None and f.locked_until is not None:
                if now < f.locked_until:
                    log.warning("login refused: %s from %s is locked for %.0f s more", who,
                                client, f.locked_until - now)
                    return AuthResult(False, reason="locked", delay_s=DELAY_MAX_S,
                                      locked_until=f.locked_until)
                del self._failures[key]  # the lockout is over: a fresh count
        stored = self._hashes.get(name, self._dummy)
        ok = verify_password(password, stored) and known
        with self._lock:
            if ok:
                self._failures.pop(key, None)
                log.info("login: %r (%s) from %s", name, self._users[name].role, client)
                return AuthResult(True, role=self._users[name].role, reason="ok")
            f = self._failures.get(key)
            if f is None or now - f.last > FAILURE_WINDOW_S:
                f = _Failures()
                self._failures.pop(key, None)
                self._failures[key] = f
                self._bound()
            f.count += 1
            f.last = now
            delay = min(DELAY_FIRST_S * 2.0 ** (f.count - 1), DELAY_MAX_S)
            why = "bad password" if known else "unknown user"
            if f.count >= LOCK_AFTER:
                f.locked_until = now + LOCK_S
                log.warning("login refused: %s from %s (%s); %d failures in a row: locked for "
                            "%.0f s", who, client, why, f.count, LOCK_S)
                return AuthResult(False, reason=f"{why}; locked", delay_s=delay,
                                  locked_until=f.locked_until)
            log.warning("login refused: %s from %s (%s; %d failure(s) in a row)", who, client,
                        why, f.count)
            return AuthResult(False, reason=why, delay_s=delay)

    def _bound(self) -> None:
        """Keep at most MAX_TRACKED names: drop the oldest that are not locked."""
        if len(self._failures) <= MAX_TRACKED:
            return
        for k in list(self._failures):
            if len(self._failures) <= MAX_TRACKED:
                break
            if self._failures[k].locked_until is None:
                del self._failures[k]


# -- the file ----------------------------------------------------------------------------------
_KEYS = {"name", "role", "scrypt"}


def load_users(path: str | Path) -> UserStore:
    """Read a users file; ConfigError (naming the file and entry) if it is missing or wrong.

    A file that others may read is loaded with a warning (the hashes are secrets too).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        mode = p.stat().st_mode
    except OSError as exc:
        raise ConfigError(f"users file {str(p)!r}: {exc.strerror or exc}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        log.warning("users file %s is readable by others (mode %o): chmod 600 it", p,
                    stat.S_IMODE(mode))
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"users file {str(p)!r}: {exc}") from None
    extra = set(doc) - {"user"}
    if extra:
        raise ConfigError(f"users file {str(p)!r}: unknown key(s) {sorted(extra)}; expected "
                          "[[user]] entries")
    entries = doc.get("user", [])
    if not isinstance(entries, list):
        raise ConfigError(f"users file {str(p)!r}: 'user' must be [[user]] entries")
    records = []
    for i, e in enumerate(entries):
        where = f"users file {str(p)!r}: [[user]] #{i + 1}"
        if not isinstance(e, dict):
            raise ConfigError(f"{where}: not a table")
        if set(e) != _KEYS:
            missing, unknown = sorted(_KEYS - set(e)), sorted(set(e) - _KEYS)
            raise ConfigError(f"{where}: missing {missing} / unknown {unknown} key(s); expected "
                              f"{sorted(_KEYS)}")
        try:
            records.append(UserRecord(e["name"], e["role"], e["scrypt"]))
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return UserStore(records, source=f"users file {str(p)!r}")


def format_users(records: Iterable[UserRecord]) -> str:
    """The TOML text of a users file (names, roles and hashes need no escaping)."""
    lines = ["# gluedose users: edit with `gluedose users add|remove|list --file FILE`", ""]
    for u in records:
        lines += ["[[user]]", f'name = "{u.name}"', f'role = "{u.role}"',
                  f'scrypt = "{u.scrypt}"', ""]
    return "\n".join(lines)


def write_users(path: str | Path, records: Iterable[UserRecord]) -> None:
    """Write a users file atomically (a temporary file in the same folder, mode 0600, fsync,
    rename): a reader sees the old file or the new one, never a part."""
    p = Path(path)
    text = format_users(sorted(records, key=lambda u: u.name))
    folder = p.parent if str(p.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ConfigError(f"users file {str(p)!r}: {exc.strerror or exc}") from None
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise ConfigError(f"users file {str(p)!r}: {exc.strerror or exc}") from None
    with contextlib.suppress(OSError):  # the rename itself durable (best effort)
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def _existing(path: Path) -> list[UserRecord]:
    return load_users(path).records() if path.exists() else []


def add_user(path: str | Path, name: str, role: str, password: str, *,
             replace: bool = False) -> None:
    """Add ``name`` with ``role`` and ``password`` to the file (created if missing).

    ConfigError if the name exists (unless ``replace``: then its role and password change).
    """
    from gluedose.security._passwords import check_password_text

    p = Path(path)
    check_name(name)
    check_role(role)
    check_password_text(password)
    users = _existing(p)
    if any(u.name == name for u in users) and not replace:
        raise ConfigError(f"users file {str(p)!r}: user {name!r} exists (--replace to change "
                          "its role and password)")
    users = [u for u in users if u.name != name]
    users.append(UserRecord(name, role, hash_password(password)))
    write_users(p, users)


def remove_user(path: str | Path, name: str) -> None:
    """Remove ``name`` from the file; ConfigError if there is no such user."""
    p = Path(path)
    users = load_users(p).records()
    if not any(u.name == name for u in users):
        raise ConfigError(f"users file {str(p)!r}: no user {name!r}")
    write_users(p, [u for u in users if u.name != name])
