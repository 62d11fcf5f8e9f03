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

Set ``NUMBA_DISABLE_JIT=1`` to run every kernel as plain Python (for debugging or coverage).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])


def kernel(func: F) -> F:
    """Compile ``func`` as a gluedose kernel (nopython, cached on disk, GIL released)."""
    return numba.njit(cache=True, nogil=True)(func)  # type: ignore[no-any-return]
