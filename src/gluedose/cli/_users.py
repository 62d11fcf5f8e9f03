"""``gluedose users add|remove|list --file FILE``: the users of the OPC UA server and the HMI.

The password is read from stdin: one line when stdin is a pipe or a file, or typed twice (not
echoed) on a terminal. It never appears on the command line, in a log or in the output.
"""

from __future__ import annotations

import argparse
import getpass
import sys
from typing import Any

from gluedose.errors import ConfigError
from gluedose.runtime._access import ROLES


def add_parser(sub: Any) -> None:
    """Register ``users`` with its subcommands."""
    u = sub.add_parser(
        "users",
        help="add, remove or list the users of the runtime's OPC UA server and HMI",
        description="Edit the users file given with --file FILE (TOML; scrypt hashes with "
        "a per-user salt; written atomically with mode 0600). Roles: viewer (reads), "
        "operator (+ setpoint, mode, manual value, alarm acknowledge/shelve), engineer "
        "(+ tuning, limits, recipes), admin (+ users). The password is read from stdin (one "
        "line), or typed twice on a terminal.",
    )
    us = u.add_subparsers(dest="users_command", required=True, parser_class=type(u))
    a = us.add_parser("add", help="add a user (password from stdin)")
    a.add_argument("name", metavar="NAME")
    a.add_argument("--role", required=True, metavar="|".join(ROLES))
    a.add_argument("--file", required=True, metavar="FILE", help="the users file (created if "
                   "missing)")
    a.add_argument("--replace", action="store_true",
                   help="change the role and password of an existing user")
    a.set_defaults(func=run_add)
    r = us.add_parser("remove", help="remove a user")
    r.add_argument("name", metavar="NAME")
    r.add_argument("--file", required=True, metavar="FILE")
    r.set_defaults(func=run_remove)
    ls = us.add_parser("list", help="list names and roles (never hashes)")
    ls.add_argument("--file", required=True, metavar="FILE")
    ls.set_defaults(func=run_list)


def read_password(stream: Any = None) -> str:
    """The new password: two hidden entries on a terminal, else one line of ``stream``."""
    stream = sys.stdin if stream is None else stream
    if stream.isatty():
        first = getpass.getpass("password: ")
        if getpass.getpass("again: ") != first:
            raise ConfigError("the two passwords differ")
        return first
    line = stream.readline()
    if not line:
        raise ConfigError("no password on stdin (expected one line)")
    return str(line).rstrip("\r\n")


def run_add(args: argparse.Namespace) -> int:
    """``gluedose users add``."""
    from gluedose.security import add_user
    from gluedose.security._users import check_name, check_role

    check_name(args.name)  # before asking for a password
    check_role(args.role, "--role")
    add_user(args.file, args.name, args.role, read_password(), replace=args.replace)
    print(f"{'changed' if args.replace else 'added'} {args.name} ({args.role}) in {args.file}",
          file=sys.stderr)
    return 0


def run_remove(args: argparse.Namespace) -> int:
    """``gluedose users remove``."""
    from gluedose.security import remove_user

    remove_user(args.file, args.name)
    print(f"removed {args.name} from {args.file}", file=sys.stderr)
    return 0


def run_list(args: argparse.Namespace) -> int:
    """``gluedose users list``: one ``NAME ROLE`` line per user."""
    from gluedose.security import load_users

    for name, role in load_users(args.file).users():
        print(f"{name} {role}")
    return 0
