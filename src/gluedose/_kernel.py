"""The compiler used for every equation kernel.

A *kernel* is a plain function in the numba-compilable subset of Python, named for what it does,
with the paper's equation number in its docstring. The same compiled object serves the scalar
controller/plant objects (one sample per call) and the batch engine (N scenarios × T steps in
one compiled loop), so there is exactly one implementation of every equation.

Kernel conventions
------------------
* ``p`` is a read-only ``float64`` parameter vector, ``x`` a ``float64`` state vector that the
  kernel updates in place (allocation-free, so the batch loop stays fast); scalars in and out.
  Layouts are documented beside each kernel as named offsets.
* No clock, no I/O, no Python objects. Input validation happens in the thin Python shells before
  a kernel is called, so a kernel never sees NaN from outside.
* ``fastmath`` is off: the scalar and batch paths must agree bit for bit.

On-disk cache
-------------
numba caches each compiled function keyed on its *own* source file only, but a cached caller
(the batch loop) contains the code of every kernel it calls. To never run a stale callee, the
cache folder is keyed on a hash of all the package's sources: ``<root>/<hash>``, where root is
``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/gluedose/numba`` (``~/.cache/...``). A
changed source means one full recompilation, never a wrong result.

Set ``NUMBA_DISABLE_JIT=1`` to run every kernel as plain Python (for debugging or coverage).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
import numba.core.config

F = TypeVar("F", bound=Callable[..., Any])


def _source_hash() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha256(numba.__version__.encode())
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _cache_dir() -> Path:
    base = os.environ.get("NUMBA_CACHE_DIR")
    if base:
        root = Path(base)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = Path(xdg) / "gluedose" / "numba"
    return root / _source_hash()


CACHE_DIR = _cache_dir()
setattr(numba.core.config, "CACHE_DIR", str(CACHE_DIR))  # noqa: B010 (untyped config)


_BLAS: Any = None


def single_threaded_blas() -> Any:
    """Context limiting BLAS to one thread, for the tiny matrices of model discretisation.

    With a multi-threaded OpenBLAS and a busy core, a 3×3 ``scipy.linalg.expm`` was measured at
    8 ms instead of 15 µs (thread hand-off latency); the sweep's own threads keep every core
    busy, so discretisation would dominate a sweep. threadpoolctl switches BLAS threading off
    for the duration of the ``with`` block only.
    """
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def with_single_threaded_blas(func: F) -> F:
    """Decorator: run ``func`` inside :func:`single_threaded_blas`."""
    import functools

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with single_threaded_blas():
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def kernel(func: F) -> F:
    """Compile ``func`` as a gluedose kernel (nopython, cached on disk, GIL released)."""
    return cast(F, numba.njit(cache=True, nogil=True)(func))


def leaf_kernel(func: F) -> F:
    """A kernel that callers inline at numba-IR level (``inline="always"``).

    For the small equation kernels a kind's update kernel composes (TD, observer, NN, law,
    plant, actuator): inlining lets numba drop the reference counting of the array views they
    take and costs little compile time. Kind update kernels and the batch loop stay
    :func:`kernel`, so each kind compiles once and the dispatch does not inline them all.
    Measured on paper-compound: 414 → ≈ 260 ns per update.
    """
    return cast(F, numba.njit(cache=True, nogil=True, inline="always")(func))


def entry_point(kernel_fn: Callable[..., Any], *example: Any) -> Callable[..., Any]:
    """The compiled entry point of ``kernel_fn`` for the types of ``example``.

    Calling it skips the dispatcher's type resolution (≈ 0.12 µs of a 0.5 µs scalar update: the
    runtime's hot loop); the shell converts its arguments to exactly those types first. The
    dispatcher itself where there is nothing compiled to bind (``NUMBA_DISABLE_JIT=1``).
    """
    compile_fn = getattr(kernel_fn, "compile", None)
    if compile_fn is None:
        return kernel_fn
    typeof: Callable[[Any], Any] = numba.typeof
    entry: Callable[..., Any] = compile_fn(tuple(typeof(a) for a in example))
    return entry


def generated_module(prefix: str, text: str) -> Any:
    """Import the generated source ``text`` as a module file in the cache folder.

    numba caches a compiled function next to the file it comes from, so generated kernels
    (the per-kind batch loops) are written as real files under
    ``CACHE_DIR/generated`` — named by a hash of their text, written atomically (concurrent
    processes write the same text) — and imported from there.
    """
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    name = f"{prefix}_{digest}"
    with _GENERATED_LOCK:  # batch threads ask for the same loop at once: import it once
        if name in sys.modules:
            return sys.modules[name]
        folder = CACHE_DIR / "generated"
        path = folder / f"{name}.py"
        if not path.is_file() or path.read_text() != text:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            os.replace(tmp, path)
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:  # pragma: no cover - a file just written
            raise ImportError(f"cannot load the generated module {path}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
        return module


_GENERATED_LOCK = threading.Lock()
