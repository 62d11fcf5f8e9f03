"""Tag maps: where a loop's signals live in a PLC, and how raw values scale to engineering units.

Engineering value = raw · ``scale`` + ``offset`` on reads; raw = (value − ``offset``) / ``scale``
on writes. Modbus values span one to four 16-bit registers (``encoding``); the bytes of a
register are big-endian (Modbus), the order of the registers is ``word_order``: ``big`` (ABCD,
most significant register first, e.g. Siemens, Schneider) or ``little`` (CDAB, many VFDs).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from gluedose.errors import ConfigError

OPCUA_TYPES = ("Double", "Float", "Int16", "UInt16", "Int32", "UInt32", "Boolean")
MODBUS_ENCODINGS = {  # name: (struct code, registers)
    "float32": ("f", 2), "float64": ("d", 4), "int16": ("h", 1), "uint16": ("H", 1),
    "int32": ("i", 2), "uint32": ("I", 2),
}
MODBUS_TABLES = ("holding", "input")
WORD_ORDERS = ("big", "little")


@dataclass(frozen=True, slots=True)
class OpcuaTag:
    """One OPC UA variable: node id, data type, scaling."""

    node: str
    type: str = "Double"
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, slots=True)
class OpcuaTags:
    """The OPC UA tag map of one loop.

    ``readback`` (optional): what the actuator really does (a VFD's actual frequency); it is
    checked against the command (status ``cv_readback``). ``y_true``, ``watchdog``: optional
    diagnostics.
    """

    pv: OpcuaTag
    cv: OpcuaTag
    y_true: OpcuaTag | None = None
    watchdog: OpcuaTag | None = None
    readback: OpcuaTag | None = None


@dataclass(frozen=True, slots=True)
class ModbusTag:
    """One Modbus value: table, first register (0-based), encoding, word order, scaling."""

    address: int
    table: str = "holding"
    encoding: str = "float32"
    word_order: str = "big"
    scale: float = 1.0
    offset: float = 0.0

    @property
    def count(self) -> int:
        """Registers the value spans."""
        return MODBUS_ENCODINGS[self.encoding][1]


@dataclass(frozen=True, slots=True)
class ModbusTags:
    """The Modbus tag map of one loop (optional tags as :class:`OpcuaTags`)."""

    pv: ModbusTag
    cv: ModbusTag
    device_id: int = 1
    y_true: ModbusTag | None = None
    watchdog: ModbusTag | None = None
    readback: ModbusTag | None = None


def to_engineering(raw: float, scale: float, offset: float) -> float:
    """raw · scale + offset."""
    return raw * scale + offset


def to_raw(value: float, scale: float, offset: float) -> float:
    """(value − offset) / scale."""
    return (value - offset) / scale


def decode_registers(regs: list[int], tag: ModbusTag) -> float:
    """Engineering value of ``tag`` from its registers."""
    code, n = MODBUS_ENCODINGS[tag.encoding]
    words = list(regs[:n])
    if len(words) != n:
        raise ValueError(f"{tag.encoding} needs {n} registers, got {len(words)}")
    if tag.word_order == "little":
        words.reverse()
    raw = struct.unpack(">" + code, struct.pack(f">{n}H", *words))[0]
    return to_engineering(float(raw), tag.scale, tag.offset)


def encode_registers(value: float, tag: ModbusTag) -> list[int]:
    """Registers of ``tag`` holding the engineering ``value``.

    Raises
    ------
    ValueError
        If the raw value does not fit the encoding (integer range, NaN in an integer).
    """
    code, n = MODBUS_ENCODINGS[tag.encoding]
    raw = to_raw(value, tag.scale, tag.offset)
    packed_value: float | int = raw
    if code not in ("f", "d"):
        if not math.isfinite(raw):
            raise ValueError(f"{raw!r} cannot be written as {tag.encoding}")
        packed_value = round(raw)
    try:
        data = struct.pack(">" + code, packed_value)
    except struct.error as exc:
        raise ValueError(f"{raw!r} does not fit {tag.encoding}: {exc}") from None
    words = list(struct.unpack(f">{n}H", data))
    if tag.word_order == "little":
        words.reverse()
    return words


def check_scale(where: str, scale: float) -> float:
    """A scale must be finite and non-zero."""
    if not (math.isfinite(scale) and scale != 0.0):
        raise ConfigError(f"{where} must be a finite non-zero number, got {scale!r}")
    return scale
