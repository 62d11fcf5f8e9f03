"""The runtime's own OPC UA server (``gluedose run --serve``): loops and alarms for SCADA.

Address space (namespace ``urn:gluedose``; every node's string NodeId is its *target*, the
path under ``Objects/Gluedose/`` the gateway, the HMI and the audit trail use)::

    Objects/Gluedose/Loops/<loop>/Setpoint        Double  (writable: operator)
                                 /ProcessValue    Double  (null, status BadNoCommunication
                                                           or BadSensorFailure, when invalid)
                                 /Output          Double  (the applied output)
                                 /Mode            String  (writable: operator)
                                 /Status          UInt32  (the status bits)
                                 /ManualValue     Double  (writable: operator)
                                 /Tuning/<name>   Double  (writable: engineer)
                                 /Limits/<name>   Double  (sp_min, sp_max, u_min, u_max)
                                 /Acknowledge()           (latched faults: operator)
    Objects/Gluedose/Alarms/<area>/<id>/State, Priority, Message (String), Active (Boolean),
                                       ShelvedUntil (Double, NaN: not shelved)
                                       Acknowledge(), Shelve(Reason, Duration [s]), Unshelve()

Values are refreshed from the :class:`~gluedose.runtime._access.RuntimeAccess` each time the
runtime calls :meth:`OpcuaServer.publish` (once a period; it only wakes the server's thread).
Every write and every method call of a client goes through the access's ``write`` with the
session's user (role check, validation, audit row, command inbox), whatever the node: a node
outside ``Objects/Gluedose`` or an attribute other than the value is refused and audited.

Security (asyncua's own defaults are not safe: a ``None`` endpoint, anonymous users, any client
certificate trusted):

* endpoints Basic256Sha256 and Aes256_Sha256_RsaPss, Sign and SignAndEncrypt only; user name
  and password logins only (:class:`~gluedose.security.UserStore`: a failed login is answered
  after its delay, without blocking the server; 5 failures lock the name for 5 minutes);
* ``insecure=True`` (development, loopback addresses only) adds the ``None`` endpoint and
  anonymous logins with ``anonymous_role`` (default viewer);
* PKI folder (``pki_dir``), as OPC UA lays it out: ``own/`` — the server's certificate and key,
  made on first start (RSA 2048, SHA-256, 5 years, the application URI in its subject
  alternative names; key file mode 0600); ``trusted/`` — client certificates (DER or PEM) that
  are accepted, exactly those (direct trust), re-read when the folder changes; ``rejected/`` —
  an unknown client certificate is written here (at most 1000 files) and refused
  (``BadCertificateUntrusted``); to trust it, move it to ``trusted/``. A certificate outside its
  validity period is refused (``BadCertificateTimeInvalid``). The certificate is checked when a
  session is created and again on every activation (the secure channel's own certificate), so a
  session cannot be opened by a client that sends none.

asyncua's roles are per service, not per node; the per-node rights live in the gateway, called
from this module's session class (asyncua 2.1: a session, processor, protocol and binary
server subclass are installed; the failed-login delay is awaited in the processor before the
refusal is sent).
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime
import gc
import hashlib
import importlib
import ipaddress
import logging
import math
import os
import socket
import threading
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from gluedose.blocks._status import Status
from gluedose.errors import ConfigError, MissingDependency
from gluedose.runtime._access import ROLES, LoopView, Principal, RuntimeAccess, WriteResult
from gluedose.security import UserStore

log = logging.getLogger(__name__)

NAMESPACE = "urn:gluedose"
CERT_DAYS = 5 * 365
MAX_REJECTED = 1000
MAX_CONNECTIONS = 64
ACTIVATION_S = 10.0  # [s] a connection that does not activate a session by then is closed
LOOP_VALUES = ("Setpoint", "ProcessValue", "Output", "Mode", "Status", "ManualValue")
ALARM_VALUES = ("State", "Priority", "Message", "Active", "ShelvedUntil")


def parse_serve_url(url: str, *, insecure: bool) -> tuple[str, int]:
    """(host, port) of ``opc.tcp://HOST:PORT``; ConfigError if malformed, or if ``insecure`` and
    the host is not a loopback address.

    Examples
    --------
    >>> parse_serve_url("opc.tcp://0.0.0.0:4841", insecure=False)
    ('0.0.0.0', 4841)
    """
    u = urlparse(url)
    try:
        port = u.port
    except ValueError:
        port = None
    if u.scheme != "opc.tcp" or not u.hostname or port is None:
        raise ConfigError(f"--serve {url!r}: expected opc.tcp://HOST:PORT")
    host = u.hostname
    if insecure:
        try:
            loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise ConfigError(f"--insecure is refused for {host!r}: only a loopback address "
                              "(127.0.0.1) may be served without security")
    return host, port


# -- PKI ---------------------------------------------------------------------------------------
def _utc_now() -> datetime.datetime:
    return datetime.datetime.now(datetime.UTC)


def cert_uris(cert: Any) -> list[str]:
    """The URIs in a certificate's subject alternative names."""
    from cryptography import x509

    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return []
    return [str(u) for u in san.get_values_for_type(x509.UniformResourceIdentifier)]


class Pki:
    """The PKI folder: own certificate and key, trusted and rejected client certificates.

    Parameters
    ----------
    folder : path
        The PKI folder (created with own/, trusted/, rejected/ when missing).
    application_uri : str
        The server's application URI (inside its certificate).
    """

    def __init__(self, folder: str | Path, application_uri: str) -> None:
        self.folder = Path(folder)
        self.application_uri = application_uri
        self.own = self.folder / "own"
        self.trusted = self.folder / "trusted"
        self.rejected = self.folder / "rejected"
        self.cert_path = self.own / "server_cert.der"
        self.key_path = self.own / "server_key.pem"
        self._trusted_sig: tuple[tuple[str, int, int], ...] | None = None
        self._trusted: dict[bytes, str] = {}
        self._lock = threading.Lock()

    def prepare(self, hostnames: list[str]) -> tuple[bytes, bytes]:
        """Create the folders; make the server's certificate and key if missing; check them.

        Returns (certificate DER, key PEM). ConfigError if they do not fit the application URI,
        are expired, or do not match each other.
        """
        from asyncua.crypto import cert_gen
        from cryptography import x509
        from cryptography.hazmat.primitives import serialization
        from cryptography.x509.oid import ExtendedKeyUsageOID

        try:
            self.own.mkdir(parents=True, exist_ok=True, mode=0o700)
            self.trusted.mkdir(exist_ok=True)
            self.rejected.mkdir(exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--pki {str(self.folder)!r}: {exc.strerror or exc}") from None
        have_cert, have_key = self.cert_path.exists(), self.key_path.exists()
        if have_cert != have_key:
            raise ConfigError(f"--pki {str(self.folder)!r}: own/ has a certificate or a key but "
                              "not both; remove own/ to make a new pair")
        if not have_cert:
            key = cert_gen.generate_private_key()
            names: list[x509.GeneralName] = [x509.UniformResourceIdentifier(self.application_uri)]
            names += [x509.DNSName(h) for h in hostnames]
            cert = cert_gen.generate_self_signed_app_certificate(
                key, "gluedose runtime", {"organizationName": "gluedose"}, names,
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH],
                days=CERT_DAYS)
            pem = cert_gen.dump_private_key_as_pem(key)
            fd = os.open(self.key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as f:
                f.write(pem)
            self.cert_path.write_bytes(cert.public_bytes(serialization.Encoding.DER))
            log.info("made the server certificate %s (%s)", self.cert_path,
                     self.application_uri)
        der, pem = self.cert_path.read_bytes(), self.key_path.read_bytes()
        if os.stat(self.key_path).st_mode & 0o077:
            log.warning("%s is readable by others: chmod 600 it", self.key_path)
        where = f"--pki {str(self.folder)!r}: own/"
        try:
            cert = x509.load_der_x509_certificate(der)
            loaded: Any = serialization.load_pem_private_key(pem, password=None)
        except ValueError as exc:
            raise ConfigError(f"{where}: unreadable certificate or key: {exc}") from None
        if self.application_uri not in cert_uris(cert):
            raise ConfigError(f"{where}: the certificate is for {cert_uris(cert)}, not "
                              f"{self.application_uri!r}; remove own/ to make a new one")
        if not cert.not_valid_before_utc <= _utc_now() <= cert.not_valid_after_utc:
            raise ConfigError(f"{where}: the certificate expired on "
                              f"{cert.not_valid_after_utc:%Y-%m-%d}; remove own/ to make a new "
                              "one (and give it to the clients)")
        pub = serialization.PublicFormat.SubjectPublicKeyInfo
        enc = serialization.Encoding.DER
        if loaded.public_key().public_bytes(enc, pub) != \
                cert.public_key().public_bytes(enc, pub):
            raise ConfigError(f"{where}: the key does not belong to the certificate")
        return der, pem

    def _load_trusted(self) -> dict[bytes, str]:
        """DER → file name of every certificate in trusted/ (re-read when the folder changed)."""
        from cryptography import x509
        from cryptography.hazmat.primitives import serialization

        try:
            files = sorted(p for p in self.trusted.iterdir() if p.is_file())
            sig = tuple((p.name, p.stat().st_mtime_ns, p.stat().st_size) for p in files)
        except OSError as exc:
            log.error("trusted/ unreadable: %s", exc)
            return {}
        if sig == self._trusted_sig:
            return self._trusted
        out: dict[bytes, str] = {}
        for p in files:
            try:
                data = p.read_bytes()
                cert = (x509.load_pem_x509_certificate(data) if b"-----BEGIN" in data
                        else x509.load_der_x509_certificate(data))
            except (OSError, ValueError) as exc:
                log.warning("trusted/%s is not a certificate (%s): ignored", p.name, exc)
                continue
            out[cert.public_bytes(serialization.Encoding.DER)] = p.name
        self._trusted_sig, self._trusted = sig, out
        return out

    def check(self, der: bytes) -> str:
        """The status code name for a client certificate: ``Good`` if trusted and valid now.

        An unknown certificate is written to rejected/ (``BadCertificateUntrusted``); one
        outside its validity period is ``BadCertificateTimeInvalid``.
        """
        from cryptography import x509

        with self._lock:
            trusted = self._load_trusted()
            try:
                cert = x509.load_der_x509_certificate(der)
            except ValueError:
                return "BadCertificateInvalid"
            if der not in trusted:
                self._reject(der, cert)
                return "BadCertificateUntrusted"
            if not cert.not_valid_before_utc <= _utc_now() <= cert.not_valid_after_utc:
                log.warning("client certificate trusted/%s refused: valid %s to %s",
                            trusted[der], cert.not_valid_before_utc, cert.not_valid_after_utc)
                return "BadCertificateTimeInvalid"
            return "Good"

    def _reject(self, der: bytes, cert: Any) -> None:
        thumb = hashlib.sha1(der).hexdigest()  # the OPC UA thumbprint
        path = self.rejected / f"{thumb}.der"
        try:
            if not path.exists():
                if sum(1 for _ in self.rejected.iterdir()) >= MAX_REJECTED:
                    log.warning("untrusted client certificate %s refused (rejected/ is full)",
                                thumb)
                    return
                path.write_bytes(der)
        except OSError as exc:
            log.error("rejected/%s not written: %s", path.name, exc)
        log.warning("untrusted client certificate refused, written to %s (subject %s, %s); "
                    "move it to trusted/ to accept it", path, cert.subject.rfc4514_string(),
                    ", ".join(cert_uris(cert)) or "no URI")


# -- the server --------------------------------------------------------------------------------
class OpcuaServer:
    """Serve a :class:`~gluedose.runtime._access.RuntimeAccess` over OPC UA, in its own thread.

    Parameters
    ----------
    access : RuntimeAccess
        The runtime (a :class:`~gluedose.runtime._gateway.Gateway`): views and the write path.
    url : str
        ``opc.tcp://HOST:PORT`` to listen on.
    users : UserStore or None
        Who may log in (None: nobody; only with ``insecure``, anonymous only).
    pki_dir : path or None
        The PKI folder (module docstring); required unless ``insecure``.
    insecure : bool, optional
        Add the ``None`` endpoint and anonymous logins (loopback addresses only).
    anonymous_role : str, optional
        The role of an anonymous client when ``insecure`` (default viewer).
    application_uri : str, optional
        Default ``urn:<hostname>:gluedose:runtime``.
    clock : callable, optional
        Monotonic time [s] for the login lockout (tests inject one).
    sleep : callable, optional
        ``async sleep(seconds)`` for the failed-login delay (tests inject one).
    """

    def __init__(self, access: RuntimeAccess, url: str, *, users: UserStore | None,
                 pki_dir: str | Path | None, insecure: bool = False,
                 anonymous_role: str = "viewer", application_uri: str | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], Awaitable[None]] | None = None) -> None:
        try:
            import asyncua  # noqa: F401
        except ImportError as e:
            raise MissingDependency("pip install 'gluedose[opcua]'") from e
        self.host, self.port = parse_serve_url(url, insecure=insecure)
        if pki_dir is None and not insecure:
            raise ConfigError("--serve needs --pki DIR (the server's certificate and the "
                              "trusted client certificates), or --insecure on loopback")
        if users is None and not insecure:
            raise ConfigError("--serve needs --users FILE (gluedose users add NAME --role ROLE "
                              "--file FILE), or --insecure on loopback")
        if anonymous_role not in ROLES:
            raise ConfigError(f"anonymous_role must be one of {list(ROLES)}, got "
                              f"{anonymous_role!r}")
        self.access = access
        self.url = url
        self.users = users
        self.insecure = insecure
        self.anonymous_role = anonymous_role
        self.application_uri = application_uri or f"urn:{socket.gethostname()}:gluedose:runtime"
        self.pki = None if pki_dir is None else Pki(pki_dir, self.application_uri)
        self.clock = clock
        self.sleep = sleep if sleep is not None else asyncio.sleep
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._wake: asyncio.Event | None = None
        self._pending = False
        self._error: BaseException | None = None
        self._ua: Any = None
        self._ns = 0
        self._nodes: dict[str, tuple[Any, Any]] = {}  # target → (NodeId, VariantType)
        self._shown: dict[str, tuple[Any, str]] = {}  # target → last (value, code) written
        self._methods: dict[Any, str] = {}  # method NodeId → target
        self._ours: set[Any] = set()  # every NodeId under Objects/Gluedose
        self._activating: Any = None  # the session being activated (set around get_user)
        self.refreshes = 0

    # -- the runtime's calls ------------------------------------------------------------------
    def start(self, timeout: float = 30.0) -> None:
        """Start the thread and wait (bounded) until the server accepts connections.

        Raises ConfigError (bad PKI, address in use) or what the server raised.
        """
        self._thread = threading.Thread(target=self._main, name="gluedose-opcua-server",
                                        daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise ConfigError(f"--serve {self.url}: the server did not start in {timeout:g} s")
        if self._error is not None:
            raise self._error

    def publish(self) -> None:
        """Refresh the values from the access soon (cheap, non-blocking; any thread).

        Calls while a refresh is pending are merged into it.
        """
        loop = self._loop
        if self._pending or loop is None or self._wake is None:
            return
        self._pending = True
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile (stopping)
            loop.call_soon_threadsafe(self._wake.set)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the server and join its thread (bounded)."""
        if self._loop is not None and self._stop is not None and self._thread is not None \
                and self._thread.is_alive():
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(self._stop.set)
            self._thread.join(timeout)

    @property
    def endpoint_url(self) -> str:
        """The endpoint URL clients connect to."""
        return f"opc.tcp://{self.host}:{self.port}/"

    # -- the server's thread ------------------------------------------------------------------
    def _main(self) -> None:
        async def body() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop, self._wake = asyncio.Event(), asyncio.Event()
            try:
                await self._start()
            except Exception as e:  # reported to the starting thread, raised there
                self._error = e if isinstance(e, ConfigError) else ConfigError(
                    f"--serve {self.url}: the server did not start: {e!r}")
                self._ready.set()
                return
            self._ready.set()
            refresher = asyncio.ensure_future(self._refresher())
            await self._stop.wait()
            refresher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await refresher
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._ua.stop(), 2.0)

        asyncio.run(body())

    async def _refresher(self) -> None:
        assert self._wake is not None  # set in body() before
        while True:
            await self._wake.wait()
            self._wake.clear()
            self._pending = False  # publishes from now on ask for another refresh
            try:
                await self._refresh()
            except Exception:  # a view that cannot be read must not stop the server
                log.exception("OPC UA server: refresh failed")

    async def _start(self) -> None:
        ua = _ua()
        logging.getLogger("asyncua").setLevel(logging.ERROR)
        # asyncua logs every refused request as an error; this module logs the refusals
        logging.getLogger("asyncua.server.uaprocessor").setLevel(logging.CRITICAL)
        srv = _make_server(self)
        await srv.init()
        srv.set_endpoint(self.endpoint_url)
        srv.set_server_name("gluedose runtime")
        await srv.set_application_uri(self.application_uri)  # before making the certificate
        srv.product_uri = "urn:gluedose"
        iserver = srv.iserver
        iserver.max_connections = MAX_CONNECTIONS
        iserver.max_pending_activation_seconds = ACTIVATION_S
        policies = []
        if self.pki is not None:
            der, pem = await asyncio.to_thread(self.pki.prepare,
                                               sorted({socket.gethostname(), self.host}))
            await srv.load_certificate(der, format="der")
            await srv.load_private_key(pem, format="pem")
            T = ua.SecurityPolicyType
            policies = [T.Basic256Sha256_Sign, T.Basic256Sha256_SignAndEncrypt,
                        T.Aes256Sha256RsaPss_Sign, T.Aes256Sha256RsaPss_SignAndEncrypt]
            srv.set_certificate_validator(self._validate_certificate)
        if self.insecure:
            policies.append(ua.SecurityPolicyType.NoSecurity)
            log.warning("OPC UA server %s: --insecure: a None endpoint and anonymous logins "
                        "(%s) are on", self.endpoint_url, self.anonymous_role)
        srv.set_security_policy(policies)
        tokens: list[type] = [ua.UserNameIdentityToken]
        if self.insecure:
            tokens.append(ua.AnonymousIdentityToken)
        srv.set_identity_tokens(tokens)
        self._ns = await srv.register_namespace(NAMESPACE)
        self._ua = srv
        await self._build()
        await srv.start()
        await self._refresh()
        # asyncua's address space is tens of thousands of objects: keep full GC passes over
        # them from stalling the control thread (as the embedded twin does)
        gc.collect()
        gc.freeze()
        log.info("OPC UA server on %s (%s)", self.endpoint_url,
                 "insecure" if self.insecure else "Sign / SignAndEncrypt")

    # -- address space ------------------------------------------------------------------------
    def _nid(self, target: str) -> Any:
        ua = _ua()
        nid = ua.NodeId(target, self._ns)
        self._ours.add(nid)
        return nid

    async def _build(self) -> None:
        ua = _ua()
        V = ua.VariantType
        srv = self._ua
        root = await srv.nodes.objects.add_object(self._nid("Gluedose"),
                                                  ua.QualifiedName("Gluedose", self._ns))
        loops = await root.add_folder(self._nid("Loops"), ua.QualifiedName("Loops", self._ns))
        alarms = await root.add_folder(self._nid("Alarms"), ua.QualifiedName("Alarms", self._ns))
        self._alarms_folder = alarms
        self._areas: dict[str, Any] = {}
        for name in self.access.loop_names():
            view = self.access.loop_view(name)
            base = f"Loops/{name}"
            obj = await loops.add_object(self._nid(base), ua.QualifiedName(name, self._ns))
            types = {"Setpoint": V.Double, "ProcessValue": V.Double, "Output": V.Double,
                     "Mode": V.String, "Status": V.UInt32, "ManualValue": V.Double}
            for item, vt in types.items():
                await self._var(obj, f"{base}/{item}", vt,
                                writable=item in ("Setpoint", "Mode", "ManualValue"))
            for folder, table, writable in (("Tuning", view.tuning, True),
                                            ("Limits", view.limits, False)):
                f = await obj.add_folder(self._nid(f"{base}/{folder}"),
                                         ua.QualifiedName(folder, self._ns))
                for p in table:
                    await self._var(f, f"{base}/{folder}/{p}", V.Double, writable=writable)
            await self._method(obj, f"{base}/Acknowledge", [])
        for area, av in self.access.alarm_views():
            await self._alarm_nodes(area, av.id)

    async def _var(self, parent: Any, target: str, vt: Any, *, writable: bool) -> None:
        ua = _ua()
        init: Any = {ua.VariantType.String: "", ua.VariantType.UInt32: 0,
                     ua.VariantType.Boolean: False}.get(vt, math.nan)
        node = await parent.add_variable(self._nid(target),
                                         ua.QualifiedName(target.rsplit("/", 1)[1], self._ns),
                                         ua.Variant(init, vt))
        if writable:
            await node.set_writable()
        self._nodes[target] = (node.nodeid, vt)

    async def _method(self, parent: Any, target: str, inputs: list[Any]) -> None:
        ua = _ua()
        def internal_only(_parent: Any, *_args: Any) -> Any:  # clients are routed to the gateway
            raise ua.uaerrors.BadUserAccessDenied

        nid = self._nid(target)
        await parent.add_method(nid, ua.QualifiedName(target.rsplit("/", 1)[1], self._ns),
                                internal_only, inputs, [])
        self._methods[nid] = target

    async def _alarm_nodes(self, area: str, aid: str) -> None:
        ua = _ua()
        V = ua.VariantType
        if area not in self._areas:
            self._areas[area] = await self._alarms_folder.add_folder(
                self._nid(f"Alarms/{area}"), ua.QualifiedName(area, self._ns))
        base = f"Alarms/{area}/{aid}"
        obj = await self._areas[area].add_object(self._nid(base),
                                                 ua.QualifiedName(aid, self._ns))
        for item, vt in (("State", V.String), ("Priority", V.String), ("Message", V.String),
                         ("Active", V.Boolean), ("ShelvedUntil", V.Double)):
            await self._var(obj, f"{base}/{item}", vt, writable=False)
        await self._method(obj, f"{base}/Acknowledge", [])
        reason = ua.Argument(Name="Reason", DataType=ua.NodeId(ua.ObjectIds.String),
                             ValueRank=-1, Description=ua.LocalizedText("why it is shelved"))
        duration = ua.Argument(Name="Duration", DataType=ua.NodeId(ua.ObjectIds.Double),
                               ValueRank=-1, Description=ua.LocalizedText("how long [s]"))
        await self._method(obj, f"{base}/Shelve", [reason, duration])
        await self._method(obj, f"{base}/Unshelve", [])

    def _values(self, view: LoopView) -> dict[str, tuple[Any, str]]:
        """target → (value, status code name) of one loop."""
        base, good = f"Loops/{view.name}", "Good"
        if view.pv is None:  # invalid this period: null with the reason's status (OPC UA)
            pv = (math.nan, "BadNoCommunication" if view.status & Status.IO_READ
                  else "BadSensorFailure")
        else:
            pv = (float(view.pv), good)
        out: dict[str, tuple[Any, str]] = {
            f"{base}/Setpoint": (float(view.sp), good),
            f"{base}/ProcessValue": pv,
            f"{base}/Output": (float(view.cv_applied), good),
            f"{base}/Mode": (view.mode, good),
            f"{base}/Status": (int(view.status), good),
            f"{base}/ManualValue": (float(view.manual_value), good),
        }
        out.update({f"{base}/Tuning/{k}": (float(v), good) for k, v in view.tuning.items()})
        out.update({f"{base}/Limits/{k}": (float(v), good) for k, v in view.limits.items()})
        return out

    async def _refresh(self) -> None:
        ua = _ua()
        values: dict[str, tuple[Any, str]] = {}
        for name in self.access.loop_names():
            values.update(self._values(self.access.loop_view(name)))
        for area, av in self.access.alarm_views():
            base = f"Alarms/{area}/{av.id}"
            if f"{base}/State" not in self._nodes:
                await self._alarm_nodes(area, av.id)
            until = math.nan if av.shelved_until is None else float(av.shelved_until)
            values.update({f"{base}/State": (av.state, "Good"),
                           f"{base}/Priority": (av.priority, "Good"),
                           f"{base}/Message": (av.message, "Good"),
                           f"{base}/Active": (bool(av.active), "Good"),
                           f"{base}/ShelvedUntil": (until, "Good")})
        now = _utc_now()
        aspace = self._ua.iserver.aspace
        for target, (v, code) in values.items():
            shown = self._shown.get(target)
            if target not in self._nodes or (shown is not None and shown[1] == code
                                             and _same(shown[0], v)):
                continue
            nid, vt = self._nodes[target]
            dv = ua.DataValue(ua.Variant(v, vt), SourceTimestamp=now, ServerTimestamp=now,
                              StatusCode=ua.StatusCode(getattr(ua.StatusCodes, code)))
            await aspace.write_attribute_value(nid, ua.AttributeIds.Value, dv)
            self._shown[target] = (v, code)
        self.refreshes += 1

    # -- security hooks (called from asyncua in the server's thread) ----------------------------
    async def _validate_certificate(self, cert: Any, app: Any) -> None:
        """CreateSession: the client's certificate must be trusted, valid and name its URI."""
        ua = _ua()
        from cryptography.hazmat.primitives import serialization

        ServiceError = importlib.import_module("asyncua.common.utils").ServiceError

        assert self.pki is not None  # installed only with a PKI
        code = self.pki.check(cert.public_bytes(serialization.Encoding.DER))
        if code == "Good" and app.ApplicationUri not in cert_uris(cert):
            log.warning("client certificate refused: it is for %s, the client says %r",
                        cert_uris(cert), app.ApplicationUri)
            code = "BadCertificateUriInvalid"
        if code != "Good":
            raise ServiceError(getattr(ua.StatusCodes, code))

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> Any:
        """asyncua's user manager: who this session is (None: refused).

        On success the session's :class:`Principal` is kept on it (``session.principal``).
        """
        rules = importlib.import_module("asyncua.crypto.permission_rules")
        User, UserRole = rules.User, rules.UserRole

        session = self._activating
        client = _client(session)
        if not certificate:  # a None channel (asyncua: None or b"")
            if not self.insecure:
                return None
        elif self.pki is None or self.pki.check(bytes(certificate)) != "Good":
            log.warning("session from %s refused: its channel's certificate is not trusted",
                        client)
            return None
        if username is None:  # anonymous (offered only when insecure)
            if not self.insecure:
                return None
            log.info("anonymous session (%s) from %s", self.anonymous_role, client)
            who = Principal("anonymous", self.anonymous_role, client)
        else:
            if self.users is None:
                return None
            r = self.users.authenticate(username, password or "", client, self.clock())
            if not r.ok:
                if session is not None:
                    session.login_delay = r.delay_s
                return None
            who = Principal(username, r.role, client)
        if session is not None:
            session.principal = who
        return User(role=UserRole.User, name=who.user)

    def principal(self, session: Any) -> Principal:
        """The gateway's view of a session's user (no role: no rights)."""
        who = getattr(session, "principal", None)
        return who if isinstance(who, Principal) else Principal("", "", _client(session))

    def write_values(self, session: Any, params: Any) -> list[Any]:
        """A client's Write: every node through the gateway (refused ones audited too)."""
        ua = _ua()
        who = self.principal(session)
        out = []
        for wv in params.NodesToWrite:
            value = _python(wv.Value)
            target = self._target(wv.NodeId)
            if target is None:
                r = self._refuse(who, wv.NodeId.to_string(), value, "BadUserAccessDenied",
                                 "only values under Objects/Gluedose may be written")
            elif wv.AttributeId != ua.AttributeIds.Value or wv.IndexRange:
                r = self._refuse(who, target, value, "BadNotWritable",
                                 "only the value (whole) may be written")
            else:
                r = self.access.write(who, target, value)
            out.append(ua.StatusCode(getattr(ua.StatusCodes, r.code)))
        return out

    def call_methods(self, session: Any, params: list[Any]) -> list[Any]:
        """A client's Call: methods under Objects/Gluedose through the gateway, others refused."""
        ua = _ua()
        who = self.principal(session)
        out = []
        for req in params:
            args = [_python_variant(a) for a in req.InputArguments]
            target = self._methods.get(req.MethodId)
            if target is None:
                r = self._refuse(who, req.MethodId.to_string(), args, "BadUserAccessDenied",
                                 "only methods under Objects/Gluedose may be called")
            elif target.endswith("/Shelve"):
                r = self.access.write(who, target, tuple(args))
            elif args:
                r = self._refuse(who, target, args, "BadInvalidArgument",
                                 f"{target.rsplit('/', 1)[1]} takes no arguments")
            else:
                r = self.access.write(who, target, True)
            out.append(ua.CallMethodResult(StatusCode=ua.StatusCode(
                getattr(ua.StatusCodes, r.code))))
        return out

    def _refuse(self, who: Principal, target: str, value: Any, code: str,
                message: str) -> WriteResult:
        refuse = getattr(self.access, "refuse", None)
        if refuse is not None:
            return refuse(who, target, value, code, message)  # type: ignore[no-any-return]
        return WriteResult(code, message)

    def _target(self, nid: Any) -> str | None:
        if nid.NamespaceIndex != self._ns or not isinstance(nid.Identifier, str):
            return None
        t = str(nid.Identifier)
        return t if t in self._nodes else (t if nid in self._ours else None)


def _ua() -> Any:
    """asyncua.ua, typed loosely (its NewType scalars would make every call a cast)."""
    return importlib.import_module("asyncua.ua")


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and bool(a == b)


def _client(session: Any) -> str:
    name = getattr(session, "name", None)
    if isinstance(name, tuple | list) and len(name) >= 2:
        return f"opc.tcp {name[0]}:{name[1]}"
    return f"opc.tcp {name}" if name else "opc.tcp ?"


def _python_variant(v: Any) -> Any:
    return None if v is None else v.Value


def _python(dv: Any) -> Any:
    return None if dv is None or dv.Value is None else dv.Value.Value


def _make_server(owner: OpcuaServer) -> Any:
    """An asyncua Server whose sessions route writes and calls through ``owner`` (asyncua 2.1).

    The subclasses: a session (write, call, activation context), an internal server (creates
    those sessions), a processor (no session over a ``None`` channel unless insecure; awaits a
    failed login's delay before the refusal is sent), its protocol and binary server.
    """
    ua = _ua()
    m = importlib.import_module
    ServiceError: Any = m("asyncua.common.utils").ServiceError
    User: Any = m("asyncua.crypto.permission_rules").User
    binary = m("asyncua.server.binary_server_asyncio")
    BinaryServer: Any = binary.BinaryServer
    OPCUAProtocol: Any = binary.OPCUAProtocol
    InternalServer: Any = m("asyncua.server.internal_server").InternalServer
    InternalSession: Any = m("asyncua.server.internal_session").InternalSession
    Server: Any = m("asyncua.server.server").Server
    UaProcessor: Any = m("asyncua.server.uaprocessor").UaProcessor

    class Session(InternalSession):  # type: ignore[misc]
        login_delay = 0.0
        principal: Principal | None = None

        def activate_session(self, params: Any, peer_certificate: Any) -> Any:
            owner._activating = self  # read by get_user (no await in between)
            try:
                return super().activate_session(params, peer_certificate)
            finally:
                owner._activating = None

        async def write(self, params: Any) -> Any:
            if not self.external:
                return await super().write(params)
            return owner.write_values(self, params)

        async def call(self, params: Any) -> Any:
            if not self.external:
                return await super().call(params)
            return owner.call_methods(self, params)

    class Internal(InternalServer):  # type: ignore[misc]
        def create_session(self, name: Any, user: Any = None, external: bool = False) -> Any:
            return Session(self, self.aspace, self.subscription_service, name,
                           user=user if user is not None else User(), external=external)

    session_types = {ua.NodeId(ua.ObjectIds.CreateSessionRequest_Encoding_DefaultBinary),
                     ua.NodeId(ua.ObjectIds.ActivateSessionRequest_Encoding_DefaultBinary)}

    class Processor(UaProcessor):  # type: ignore[misc]
        async def _process_message(self, typeid: Any, requesthdr: Any, seqhdr: Any,
                                   body: Any) -> Any:
            if typeid in session_types and not owner.insecure and \
                    self._connection.security_policy.Mode == ua.MessageSecurityMode.None_:
                raise ServiceError(ua.StatusCodes.BadSecurityModeRejected)
            try:
                return await super()._process_message(typeid, requesthdr, seqhdr, body)
            except (ServiceError, ua.uaerrors.UaStatusCodeError):
                s = self.session
                delay = getattr(s, "login_delay", 0.0)
                if delay > 0:
                    s.login_delay = 0.0
                    await owner.sleep(delay)  # this connection waits; the others go on
                raise

    class Protocol(OPCUAProtocol):  # type: ignore[misc]
        def connection_made(self, transport: Any) -> None:
            super().connection_made(transport)
            if getattr(self, "processor", None) is not None:  # None: refused (too many)
                p = Processor(self.iserver, self.transport, self.limits)
                p.set_policies(self.policies)
                self.processor = p

    class Binary(BinaryServer):  # type: ignore[misc]
        def _make_protocol(self) -> Any:
            return Protocol(iserver=self.iserver, policies=self._policies, clients=self.clients,
                            closing_tasks=self.closing_tasks, limits=self.limits)

    class Srv(Server):  # type: ignore[misc]
        async def start(self) -> None:  # Server.start with our binary server
            await self._setup_server_nodes()
            await self.iserver.start()
            host, port = self._get_bind_socket_info()
            self.bserver = Binary(self.iserver, host, port, self.limits)
            self.bserver.set_policies(self._policies)
            try:
                await self.bserver.start()
            except Exception:
                await self.iserver.stop()
                raise

    return Srv(iserver=Internal(user_manager=owner))
