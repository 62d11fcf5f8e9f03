"""The audit trail's hash chain: every write attempt (accepted or refused) is one row.

Each row carries ``prev_hash`` (the previous row's ``hash``; 64 zeros for the first row) and

    hash = SHA-256( JSON [id, wall, user, role, client, target, old, new, result, prev_hash] )

(compact JSON, UTF-8, floats in their shortest round-trip form, NULL as ``null``). The writer
computes it as it assigns the id, in order, so the chain is sequential. :func:`verify_audit`
walks the rows in id order and names the first row that was changed (its hash no longer matches
its fields), deleted (an id is missing, or the next row's ``prev_hash`` is not the hash before
it), or inserted or replaced (a row whose ``prev_hash`` is not its predecessor's hash). Rows
appended at the end with a recomputed chain, or the last rows deleted, can only be found against
a head hash kept elsewhere (``expect_head``): ``gluedose audit list`` prints it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

GENESIS = "0" * 64


def chain_hash(id_: int, wall: float, user: str | None, role: str | None, client: str | None,
               target: str | None, old: str | None, new: str | None, result: str | None,
               prev_hash: str) -> str:
    """SHA-256 (hex) of one audit row's fields and the previous row's hash.

    Examples
    --------
    >>> h = chain_hash(1, 0.5, "ann", "operator", "hmi", "flow/Setpoint", "5", "6", "ok",
    ...                GENESIS)
    >>> len(h), h == chain_hash(1, 0.5, "ann", "operator", "hmi", "flow/Setpoint", "5", "7",
    ...                          "ok", GENESIS)
    (64, False)
    """
    body = json.dumps([int(id_), float(wall), user, role, client, target, old, new, result,
                       prev_hash], separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(body.encode("utf-8")).hexdigest()


@dataclass(frozen=True, slots=True)
class AuditCheck:
    """The result of :func:`verify_audit`.

    Attributes
    ----------
    ok : bool
        The chain is intact.
    rows : int
        Rows checked.
    bad_id : int or None
        The id of the first bad row (or of the row after a deletion).
    reason : str
        One line: what is wrong where (empty when ok).
    head : str
        The hash of the last row (:data:`GENESIS` when there is none).
    """

    ok: bool
    rows: int
    bad_id: int | None
    reason: str
    head: str


def verify_audit(rows: Iterable[Sequence[Any]], expect_head: str | None = None) -> AuditCheck:
    """Check the chain over audit rows in id order (the columns of the ``audit`` table).

    Parameters
    ----------
    rows : iterable of sequences
        ``(id, wall, user, role, client, target, old, new, result, prev_hash, hash)``.
    expect_head : str, optional
        The last row's hash as recorded elsewhere: finds rows appended or deleted at the end.

    Examples
    --------
    >>> h1 = chain_hash(1, 1.0, "a", "operator", "c", "x", "1", "2", "ok", GENESIS)
    >>> h2 = chain_hash(2, 2.0, "a", "operator", "c", "x", "2", "3", "ok", h1)
    >>> good = [(1, 1.0, "a", "operator", "c", "x", "1", "2", "ok", GENESIS, h1),
    ...         (2, 2.0, "a", "operator", "c", "x", "2", "3", "ok", h1, h2)]
    >>> verify_audit(good).ok
    True
    >>> verify_audit([good[0], (2, 2.0, "a", "operator", "c", "x", "2", "9", "ok", h1, h2)]
    ...              ).reason
    'audit row 2 was changed: its hash does not match its fields'
    """
    prev = GENESIS
    expect_id = 1
    n = 0
    for row in rows:
        n += 1
        id_, wall, user, role, client, target, old, new, result, prev_hash, hash_ = row
        id_ = int(id_)
        if id_ != expect_id:
            what = (f"audit row {expect_id} was deleted" if id_ > expect_id else
                    f"audit row {id_} is out of order")
            if id_ > expect_id + 1:
                what = f"audit rows {expect_id}–{id_ - 1} were deleted"
            return AuditCheck(False, n, expect_id if id_ > expect_id else id_,
                              f"{what} (the next row is {id_})", prev)
        if prev_hash != prev:
            return AuditCheck(False, n, id_, f"audit row {id_} was inserted or replaced, or the "
                              f"row before it changed: its prev_hash is not the hash of row "
                              f"{id_ - 1}" if id_ > 1 else "audit row 1 was inserted or "
                              "replaced: its prev_hash is not the chain's start", prev)
        try:
            want = chain_hash(id_, float(wall), user, role, client, target, old, new, result,
                              prev_hash)
        except (TypeError, ValueError):
            want = ""
        if hash_ != want:
            return AuditCheck(False, n, id_,
                              f"audit row {id_} was changed: its hash does not match its fields",
                              prev)
        prev = str(hash_)
        expect_id += 1
    if expect_head is not None and expect_head != prev:
        return AuditCheck(False, n, expect_id,
                          f"the chain ends at row {expect_id - 1} with a head other than the one "
                          "recorded: rows were deleted or appended at the end", prev)
    return AuditCheck(True, n, None, "", prev)
