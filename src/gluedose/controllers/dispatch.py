"""Batch ids of the registered update kernels (the batch engine's side of the registry).

numba does not cache functions that take other compiled functions as arguments, so the batch
loop cannot receive a kind's kernel as a parameter and still be cached on disk. Instead every
update kernel registered with :func:`~gluedose.controllers.register_kind` gets a small integer
id here, and the batch engine compiles its loop once per kernel, with that kernel bound in
(:func:`gluedose.simulation._batch.loop_for`, generated from the loop's own source into the
numba cache folder). So a new kind needs no edit here, and a registered kernel always has a
batch path.
"""

from __future__ import annotations

from gluedose.controllers._protocol import UpdateKernel
from gluedose.controllers._registry import controller_kinds
from gluedose.errors import ConfigError


def _registered_kernels() -> list[UpdateKernel]:
    seen: dict[int, UpdateKernel] = {}
    for info in controller_kinds().values():
        if info.update is not None:
            seen.setdefault(id(info.update), info.update)
    return sorted(seen.values(), key=lambda k: (k.__module__, k.__name__))


KERNELS: list[UpdateKernel] = _registered_kernels()
KERNEL_IDS: dict[UpdateKernel, int] = {k: i for i, k in enumerate(KERNELS)}


def kernel_of(kid: int) -> UpdateKernel:
    """The update kernel of batch id ``kid``."""
    return KERNELS[kid]


def kernel_id(update: UpdateKernel) -> int:
    """The batch id of a registered update kernel; ConfigError for an unregistered one."""
    try:
        return KERNEL_IDS[update]
    except KeyError:
        raise ConfigError(
            f"controller kernel {getattr(update, '__name__', update)!r} is not the update kernel "
            "of a registered kind (register_kind(..., update=...))"
        ) from None
