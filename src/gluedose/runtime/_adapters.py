"""The PLC protocols the runtime speaks, by URL scheme (a new protocol: one module, one line).

``--plant`` is ``twin`` (the embedded twin) or a URL whose scheme names an adapter here:
``opc.tcp://HOST:PORT[/path]`` or ``modbus://HOST:PORT``.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from gluedose.errors import ConfigError
from gluedose.runtime import _io_modbus, _io_opcua
from gluedose.runtime._plantio import Adapter

ADAPTERS: dict[str, Adapter] = {a.scheme: a for a in (_io_opcua.ADAPTER, _io_modbus.ADAPTER)}


def parse_plant(text: str, where: str = "--plant") -> tuple[str, str, int]:
    """``twin`` | ``SCHEME://HOST:PORT[/path]`` of an adapter → (scheme, host, port)."""
    if text == "twin":
        return "twin", "", 0
    try:
        u = urlsplit(text)
        port = u.port
    except ValueError:
        port, u = None, None
    if u is None or u.scheme not in ADAPTERS or not u.hostname or port is None:
        forms = ", ".join(f"{s}://HOST:PORT" for s in ADAPTERS)
        raise ConfigError(f"{where} {text!r}: expected twin, {forms}")
    return u.scheme, u.hostname, port
