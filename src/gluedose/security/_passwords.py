"""Password hashes: scrypt with a per-user random salt, compared in constant time.

A hash is one string, ``"<n>$<r>$<p>$<salt b64>$<hash b64>"``: the scrypt cost parameters
travel with it, so raising the defaults later keeps every stored hash verifiable. The defaults
(n = 2**14, r = 8, p = 5: 16 MiB, about 0.1–0.3 s of one core) are one of the equivalent
settings OWASP's Password Storage Cheat Sheet lists (its minimum is n = 2**17, r = 8, p = 1, or
the same work split as n = 2**14, r = 8, p = 5, which needs an eighth of the memory).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import os
from dataclasses import dataclass

from gluedose.errors import ConfigError

SCRYPT_N = 2**14
SCRYPT_R = 8
SCRYPT_P = 5
SALT_BYTES = 16
HASH_BYTES = 32
MAX_PASSWORD_BYTES = 1024  # longer input is refused (bounded work per login)
MIN_PASSWORD_CHARS = 8


@dataclass(frozen=True, slots=True)
class ScryptHash:
    """A parsed scrypt hash: cost parameters, salt and derived key."""

    n: int
    r: int
    p: int
    salt: bytes
    key: bytes

    @classmethod
    def parse(cls, text: str) -> ScryptHash:
        """Parse ``"<n>$<r>$<p>$<salt b64>$<hash b64>"``; ValueError naming what is wrong.

        Examples
        --------
        >>> h = ScryptHash.parse(hash_password("correct horse", n=16, r=1, p=1))
        >>> (h.n, h.r, h.p, len(h.salt), len(h.key))
        (16, 1, 1, 16, 32)
        """
        parts = text.split("$") if isinstance(text, str) else []
        if len(parts) != 5:
            raise ValueError("expected <n>$<r>$<p>$<salt>$<hash>")
        try:
            n, r, p = (int(x) for x in parts[:3])
            salt = base64.b64decode(parts[3], validate=True)
            key = base64.b64decode(parts[4], validate=True)
        except (ValueError, binascii.Error):
            raise ValueError("n, r, p must be integers and salt, hash base64") from None
        if n < 2 or n & (n - 1) or not 1 <= r <= 64 or not 1 <= p <= 64 or n > 2**20:
            raise ValueError(f"scrypt parameters out of range: n={n}, r={r}, p={p}")
        if len(salt) < 8 or len(key) < 16:
            raise ValueError("salt or hash too short")
        return cls(n, r, p, salt, key)

    def format(self) -> str:
        """The one-string form stored in the users file."""
        b64 = base64.b64encode
        return (f"{self.n}${self.r}${self.p}${b64(self.salt).decode('ascii')}$"
                f"{b64(self.key).decode('ascii')}")


def _derive(password: bytes, h: ScryptHash) -> bytes:
    # scrypt(P, S, N, r, p, dkLen) (Percival 2009, RFC 7914); memory 128·r·N bytes
    return hashlib.scrypt(password, salt=h.salt, n=h.n, r=h.r, p=h.p,
                          maxmem=130 * h.r * h.n + 2**20, dklen=len(h.key))


def check_password_text(password: str) -> bytes:
    """The UTF-8 bytes of a new password; ConfigError if it is too short or too long."""
    if not isinstance(password, str) or len(password) < MIN_PASSWORD_CHARS:
        raise ConfigError(f"the password must have at least {MIN_PASSWORD_CHARS} characters")
    raw = password.encode("utf-8")
    if len(raw) > MAX_PASSWORD_BYTES:
        raise ConfigError(f"the password must have at most {MAX_PASSWORD_BYTES} bytes")
    return raw


def hash_password(password: str, *, n: int | None = None, r: int | None = None,
                  p: int | None = None) -> str:
    """Hash ``password`` with scrypt and a fresh random salt.

    Parameters
    ----------
    password : str
        The password (UTF-8; at most :data:`MAX_PASSWORD_BYTES` bytes).
    n, r, p : int, optional
        scrypt cost parameters (n a power of two); default :data:`SCRYPT_N`,
        :data:`SCRYPT_R`, :data:`SCRYPT_P`.

    Returns
    -------
    str
        ``"<n>$<r>$<p>$<salt b64>$<hash b64>"``.
    """
    raw = password.encode("utf-8")
    if len(raw) > MAX_PASSWORD_BYTES:
        raise ConfigError(f"the password must have at most {MAX_PASSWORD_BYTES} bytes")
    h = ScryptHash(SCRYPT_N if n is None else n, SCRYPT_R if r is None else r,
                   SCRYPT_P if p is None else p, os.urandom(SALT_BYTES), b"\0" * HASH_BYTES)
    h = ScryptHash.parse(h.format())  # the same checks as a stored hash
    return ScryptHash(h.n, h.r, h.p, h.salt, _derive(raw, h)).format()


def verify_password(password: str, stored: ScryptHash) -> bool:
    """Whether ``password`` matches ``stored`` (constant-time comparison of the keys)."""
    raw = password.encode("utf-8") if isinstance(password, str) else b""
    ok_len = 0 < len(raw) <= MAX_PASSWORD_BYTES
    # an over-long or empty password still costs one derivation (same time as a wrong one)
    key = _derive(raw if ok_len else b"\0", stored)
    return hmac.compare_digest(key, stored.key) and ok_len
