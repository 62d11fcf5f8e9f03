"""The typed reader of one TOML table (or any mapping of settings) every config file uses.

Scenario files, line scenarios, runtime configurations and a controller kind's ``[controller]``
parameters are all read through :class:`TableReader`: every error names the file, the table and
the key with the value, and :meth:`TableReader.done` rejects the keys that were never read.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

from gluedose._validation import bool_param, finite_param, nonnegative_param, positive_param
from gluedose.errors import ConfigError

T = TypeVar("T")


class TableReader:
    """Typed access to one TOML table; every message names file, table and key.

    Parameters
    ----------
    data : object
        The table (must be a mapping).
    file : str
        Where it came from (path or ``built-in:name``).
    label : str
        How messages show the table: ``"[run]"``, ``"[layers.core.case]"``,
        ``"[[faults]][1]"``, or ``""`` for the top level.
    """

    def __init__(self, data: Any, file: str, label: str = "") -> None:
        self.file = file
        self.label = label
        if not isinstance(data, dict):
            raise ConfigError(f"{file}: {label or 'the document'} must be a table, got {data!r}")
        self.data: dict[str, Any] = data
        self._read: set[str] = set()

    def name(self, key: str) -> str:
        """``file: [table].key`` (``file: key`` at the top level)."""
        return f"{self.file}: {self.label}.{key}" if self.label else f"{self.file}: {key}"

    def where(self) -> str:
        """``file: [table]``."""
        return f"{self.file}: {self.label}" if self.label else self.file

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        """The value as given (marks the key read)."""
        self._read.add(key)
        return self.data.get(key, default)

    def number(self, key: str, default: Any = None, *, allow_inf: bool = False) -> Any:
        """A finite number (±inf if ``allow_inf``), or ``default`` when absent."""
        self._read.add(key)
        if key not in self.data:
            return default
        v = self.data[key]
        if allow_inf and isinstance(v, float) and math.isinf(v):
            return v
        return finite_param(self.name(key), v)

    def positive(self, key: str, default: Any = None) -> Any:
        """A finite number > 0, or ``default`` when absent."""
        v = self.number(key)
        return default if v is None else positive_param(self.name(key), v)

    def nonnegative(self, key: str, default: Any = None) -> Any:
        """A finite number >= 0, or ``default`` when absent."""
        v = self.number(key)
        return default if v is None else nonnegative_param(self.name(key), v)

    def integer(self, key: str, default: int, *, minimum: int | None = None) -> int:
        """An integer (>= ``minimum`` if given)."""
        self._read.add(key)
        v = self.data.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or (minimum is not None and v < minimum):
            need = "an integer" if minimum is None else f"an integer >= {minimum}"
            raise ConfigError(f"{self.name(key)} must be {need}, got {v!r}")
        return v

    def string(self, key: str, default: str | None = None) -> str | None:
        """A string, or ``default`` when absent."""
        self._read.add(key)
        if key not in self.data:
            return default
        v = self.data[key]
        if not isinstance(v, str):
            raise ConfigError(f"{self.name(key)} must be a string, got {v!r}")
        return v

    def boolean(self, key: str, default: bool) -> bool:
        """A TOML boolean."""
        self._read.add(key)
        return bool_param(self.name(key), self.data.get(key, default))

    def choice(self, key: str, default: str, options: tuple[str, ...]) -> str:
        """One of ``options``."""
        self._read.add(key)
        v = self.data.get(key, default)
        if v not in options:
            raise ConfigError(f"{self.name(key)} must be one of {list(options)}, got {v!r}")
        return str(v)

    def numbers(self, key: str, default: Any = None) -> Any:
        """A non-empty list of finite numbers, or ``default`` when absent."""
        self._read.add(key)
        if key not in self.data:
            return default
        v = self.data[key]
        if not isinstance(v, list | tuple) or not v:
            raise ConfigError(f"{self.name(key)} must be a non-empty list of numbers, got {v!r}")
        return tuple(finite_param(f"{self.name(key)}[{i}]", x) for i, x in enumerate(v))

    def records(
        self, key: str, fields: tuple[str, ...], optional: tuple[str, ...] = ()
    ) -> list[tuple[float, ...]]:
        """A list of inline tables of numbers with exactly ``fields`` (``optional`` default 0)."""
        out = []
        for t in self.tables(key):
            values = tuple(t.number(f, 0.0) for f in fields)
            t.done(fields)
            t.required(*(f for f in fields if f not in optional))
            out.append(values)
        return out

    def table(self, key: str) -> TableReader:
        """The sub-table ``key`` (empty when absent)."""
        self._read.add(key)
        label = f"{self.label}.{key}" if self.label.startswith("[[") else (
            f"[{self.label[1:-1]}.{key}]" if self.label else f"[{key}]"
        )
        return TableReader(self.data.get(key, {}), self.file, label)

    def tables(self, key: str) -> list[TableReader]:
        """The array of tables ``key`` (empty when absent)."""
        self._read.add(key)
        v = self.data.get(key, [])
        if not isinstance(v, list):
            raise ConfigError(f"{self.name(key)} must be a list of tables, got {v!r}")
        if self.label:
            labels = [f"{self.label}.{key}[{i}]" for i in range(len(v))]
        else:
            labels = [f"[[{key}]][{i}]" for i in range(len(v))]
        return [TableReader(x, self.file, lab) for x, lab in zip(v, labels, strict=True)]

    def required(self, *keys: str) -> None:
        """Raise naming the first of ``keys`` that is missing."""
        for key in keys:
            if key not in self.data:
                raise ConfigError(f"{self.where()}: missing required key {key!r}")

    def done(self, expected: tuple[str, ...] | None = None) -> None:
        """Raise naming every key that was not read (``expected`` for the message)."""
        unknown = sorted(set(self.data) - self._read)
        if unknown:
            allowed = sorted(expected if expected is not None else self._read)
            what = "table(s) or key(s)" if not self.label else "key(s)"
            raise ConfigError(f"{self.where()}: unknown {what} {unknown}; expected some of "
                              f"{allowed}")

    def build(self, cls: Callable[..., T], **kwargs: Any) -> T:
        """``cls(**kwargs)`` (None values dropped), naming this table in any ConfigError."""
        kwargs = {k: v for k, v in kwargs.items() if v is not None}
        try:
            return cls(**kwargs)
        except ConfigError as e:
            raise ConfigError(f"{self.where()}: {e}") from None
