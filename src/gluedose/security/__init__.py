"""Users, passwords and logins of the runtime's OPC UA server and web HMI.

Pure and synchronous (no sockets, no clock: the caller passes ``now``): the users file
(:func:`load_users`, :func:`add_user`, :func:`remove_user`), scrypt hashes
(:func:`hash_password`) and :meth:`UserStore.authenticate` with its delays and lockout. What a
role may write is the role table of :mod:`gluedose.runtime._access`.
"""

from gluedose.security._passwords import (
    MIN_PASSWORD_CHARS,
    ScryptHash,
    hash_password,
    verify_password,
)
from gluedose.security._users import (
    DELAY_FIRST_S,
    DELAY_MAX_S,
    LOCK_AFTER,
    LOCK_S,
    AuthResult,
    UserRecord,
    UserStore,
    add_user,
    load_users,
    remove_user,
    write_users,
)

__all__ = [
    "DELAY_FIRST_S",
    "DELAY_MAX_S",
    "LOCK_AFTER",
    "LOCK_S",
    "MIN_PASSWORD_CHARS",
    "AuthResult",
    "ScryptHash",
    "UserRecord",
    "UserStore",
    "add_user",
    "hash_password",
    "load_users",
    "remove_user",
    "verify_password",
    "write_users",
]
