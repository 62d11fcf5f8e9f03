"""Controller kinds, one module each.

To add a kind, write one module here: a compiled update kernel ``update(p, q, x, y, r) -> u``
and a builder decorated with ``@register_kind("name", "summary", update=kernel)`` (see
:mod:`gluedose.controllers._registry`). :func:`load_kinds` imports every module of this package,
so the kind is then known to the CLI, scenario files, both engines (the batch loop is
compiled per registered kernel) and the contract tests, which run over every registered kind.
"""

from __future__ import annotations

import importlib
import pkgutil

_LOADED = False


def load_kinds() -> None:
    """Import every kind module of this package (once), which registers its kinds."""
    global _LOADED
    if _LOADED:
        return
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")
    _LOADED = True
