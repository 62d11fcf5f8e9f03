"""``gluedose audit verify DB`` and ``gluedose audit list DB``: the hash-chained audit trail.

``verify`` exits 0 when the chain is whole and 1 naming the first changed, deleted or inserted
row; ``--head HASH`` (printed by ``list`` and ``verify``, recorded elsewhere) also finds rows
appended or deleted at the end. DB is a path, ``sqlite:///PATH`` or ``postgresql://…``
(``?plant=…&line=…``: one chain per plant and line).
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime
from typing import Any


def add_parser(sub: Any) -> None:
    """Register ``audit``."""
    a = sub.add_parser(
        "audit",
        help="verify or list the audit trail (every write attempt, hash-chained)",
        description="The audit trail of a historian: every write attempt by a person or a "
        "client, accepted or refused, one row each, hash-chained (hash = SHA-256 of the row's "
        "fields and the previous row's hash).",
    )
    asub = a.add_subparsers(dest="audit_command", required=True, metavar="verify|list")
    v = asub.add_parser("verify", help="check the chain; exit 1 naming the first bad row")
    v.add_argument("db", metavar="DB", help="history.sqlite, sqlite:///PATH or postgresql://…")
    v.add_argument("--head", metavar="HASH",
                   help="the last row's hash as recorded elsewhere (finds rows appended or "
                   "deleted at the end)")
    v.set_defaults(func=run_verify)
    ls = asub.add_parser("list", help="print the audit rows and the chain's head hash")
    ls.add_argument("db", metavar="DB", help="history.sqlite, sqlite:///PATH or postgresql://…")
    ls.add_argument("--last", metavar="N", type=int, default=50,
                    help="only the last N rows (default 50; 0: all)")
    ls.set_defaults(func=run_list)


def run_verify(args: argparse.Namespace) -> int:
    """Exit 0 if the chain is whole, 1 (one line naming the row) if not."""
    from gluedose.historian import open_reader, verify_audit

    reader = open_reader(args.db)
    try:
        check = verify_audit(reader.audit_rows(), expect_head=args.head)
    finally:
        reader.close()
    if not check.ok:
        print(f"gluedose audit verify: {reader.source}: {check.reason}", file=sys.stderr)
        return 1
    print(f"audit chain intact: {check.rows} rows, head {check.head}")
    return 0


def run_list(args: argparse.Namespace) -> int:
    """Print the rows (the last N), then the head hash."""
    from collections import deque

    from gluedose.errors import ConfigError
    from gluedose.historian import GENESIS, open_reader

    if args.last < 0:
        raise ConfigError(f"--last must be >= 0, got {args.last}")
    reader = open_reader(args.db)
    try:
        rows: deque[tuple[Any, ...]] = deque(maxlen=args.last or None)
        n = 0
        for row in reader.audit_rows():
            rows.append(row)
            n += 1
    finally:
        reader.close()
    print("id  time                 user  role  client  target  old  new  result")
    for r in rows:
        when = datetime.fromtimestamp(float(r[1])).strftime("%Y-%m-%d %H:%M:%S")
        print("  ".join(["" if v is None else str(v) for v in (r[0], when, *r[2:9])]))
    head = rows[-1][10] if rows else GENESIS
    print(f"({n} rows; head {head})")
    return 0
