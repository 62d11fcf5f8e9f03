"""Store URLs, as SQLAlchemy names its engines: ``sqlite:///PATH`` or ``postgresql://…``."""

from __future__ import annotations

from urllib.parse import urlsplit

from gluedose.errors import ConfigError

SCHEMES = ("sqlite", "postgresql")


def parse_url(url: str, *, where: str = "historian url") -> tuple[str, str]:
    """``(kind, target)``: ``("sqlite", path)`` or ``("postgresql", url)``.

    ``sqlite:///relative/file.sqlite`` and ``sqlite:////absolute/file.sqlite`` as in
    SQLAlchemy; ``postgres://`` is taken as ``postgresql://``; anything without ``://`` is a
    path to a SQLite file.

    Examples
    --------
    >>> parse_url("sqlite:///run/history.sqlite")
    ('sqlite', 'run/history.sqlite')
    >>> parse_url("sqlite:////var/lib/gluedose/h.sqlite")
    ('sqlite', '/var/lib/gluedose/h.sqlite')
    >>> parse_url("history.sqlite")
    ('sqlite', 'history.sqlite')
    >>> parse_url("postgresql://gd@127.0.0.1:5432/plant")[0]
    'postgresql'
    """
    text = str(url).strip()
    if not text:
        raise ConfigError(f"{where}: empty")
    if "://" not in text:
        return "sqlite", text
    scheme, _, rest = text.partition("://")
    scheme = scheme.lower()
    if scheme == "sqlite":
        if not rest.startswith("/") or rest == "/":
            raise ConfigError(f"{where} {url!r}: expected sqlite:///PATH (three slashes; four "
                              "for an absolute path)")
        return "sqlite", rest[1:]
    if scheme in ("postgresql", "postgres") or scheme.startswith("postgresql+"):
        parts = urlsplit("postgresql://" + rest)
        if not parts.hostname and not parts.path.strip("/"):
            raise ConfigError(f"{where} {url!r}: expected postgresql://user@host:port/database")
        try:
            port = parts.port
        except ValueError:
            raise ConfigError(f"{where} {url!r}: the port is not a number in 1..65535"
                              ) from None
        if port is not None and not 0 < port < 65536:
            raise ConfigError(f"{where} {url!r}: the port is not a number in 1..65535")
        return "postgresql", "postgresql://" + rest
    raise ConfigError(f"{where} {url!r}: unknown scheme {scheme!r}; expected sqlite:///PATH, "
                      "postgresql://user@host:port/db or a path")
