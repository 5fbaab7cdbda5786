"""OPC UA server (asyncua) over the same process image as the S7 server.

Every tag is a typed variable ``ns=<ns>;s=<tag name>`` in a folder per area (``DB10``, ``I``,
``Q``, ``M``) under the object ``PLC``; units are ``EngineeringUnits`` properties, and the
access level follows the tag table (a read-only tag answers writes with BadUserAccessDenied).
Values are not copied: a read calls back into the image and a write lands in it (under the
image lock), so an S7 client and an OPC UA client see the same memory.

Subscriptions work: changes made by the scan or by S7 clients are pushed to monitored items
every ``publish_interval_s`` (50 ms). Methods on ``PLC``: ``Advance(k) -> cycle_count``
(virtual-time lock-step), ``Run()``, ``Stop()``, ``SaveSnapshot(slot)``,
``RestoreSnapshot(slot)``, and, when the program has the RL handshake
block, ``RlStep(command, seed, action, action_vec, k) -> (state_seq, reward, done, safe,
state)``: one call writes the action, bumps ``action_seq``, runs k scans and returns the
result. Writing k to ``sys.advance`` works too, as over S7.

Security: on a loopback endpoint the policy is None with anonymous login; on any other
address (or with ``security="sign_encrypt"``) only Basic256Sha256 SignAndEncrypt with a user
name and password is offered and anonymous login is refused. The server's certificate and key
are created at first start in ``pki_dir`` (default ``~/.cache/dem-cosim/pki``, or
``$COSIM_PKI_DIR``). Client certificates placed in ``pki_dir/trusted/`` (DER or PEM) form
the trust list: when it is not empty, only those clients can open a secure channel; when it
is empty, any client certificate is accepted and the password alone authenticates the user
(``trust_list_active`` says which).
"""

from __future__ import annotations

import asyncio
import hmac
import os
import socket
import threading
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal
from urllib.parse import urlparse

from asyncua import Server, ua, uamethod
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.server.user_managers import UserManager
from cryptography.x509.oid import ExtendedKeyUsageOID

from plc_emulator.errors import PlcError
from plc_emulator.image import TagDef, area_label
from plc_emulator.runtime import CpuState, PlcRuntime
from plc_emulator.servers.s7 import host_is_loopback

Security = Literal["auto", "none", "sign_encrypt"]
VARIANT_TYPES = {
    "BOOL": ua.VariantType.Boolean,
    "BYTE": ua.VariantType.Byte,
    "USINT": ua.VariantType.Byte,
    "SINT": ua.VariantType.SByte,
    "WORD": ua.VariantType.UInt16,
    "UINT": ua.VariantType.UInt16,
    "INT": ua.VariantType.Int16,
    "DWORD": ua.VariantType.UInt32,
    "UDINT": ua.VariantType.UInt32,
    "DINT": ua.VariantType.Int32,
    "REAL": ua.VariantType.Float,
    "LREAL": ua.VariantType.Double,
    "TIME": ua.VariantType.Double,  # seconds
}


def default_pki_dir() -> Path:
    """Where certificates live: ``$COSIM_PKI_DIR`` or ``~/.cache/dem-cosim/pki``."""
    return Path(os.environ.get("COSIM_PKI_DIR", Path.home() / ".cache" / "dem-cosim" / "pki"))


class PasswordUserManager(UserManager):
    """User name and password logins; anonymous and unknown users get no session."""

    def __init__(self, users: Mapping[str, str]):
        self.users = dict(users)

    def get_user(
        self, iserver: Any, username: str | None = None, password: str | None = None, certificate: Any = None
    ) -> User | None:
        expected = self.users.get(username or "")
        if username is None or expected is None or password is None:
            return None
        return User(role=UserRole.User, name=username) if hmac.compare_digest(password, expected) else None


class OpcUaServer:
    """asyncua server on its own event-loop thread, serving one runtime's tags and methods."""

    def __init__(
        self,
        runtime: PlcRuntime,
        endpoint: str = "opc.tcp://127.0.0.1:4840",
        security: Security = "auto",
        users: Mapping[str, str] | None = None,
        pki_dir: Path | None = None,
    ):
        url = urlparse(endpoint)
        if url.scheme != "opc.tcp" or not url.hostname:
            raise PlcError(f"OPC UA endpoint '{endpoint}': write it as opc.tcp://HOST:PORT")
        port = 4840 if url.port is None else url.port
        if port == 0:
            port = _free_port(url.hostname)
        self.host, self.port = url.hostname, port
        self.endpoint = f"opc.tcp://{self.host}:{self.port}"
        self.secure = security == "sign_encrypt" or (security == "auto" and not host_is_loopback(self.host))
        if self.secure and not users:
            raise PlcError(
                f"OPC UA endpoint {self.endpoint} is secured (Basic256Sha256 SignAndEncrypt with "
                f"user and password) but no user is configured; set COSIM_PLC_OPCUA_USER and "
                f"COSIM_PLC_OPCUA_PASSWORD or listen on 127.0.0.1"
            )
        self.runtime = runtime
        self.image = runtime.image
        self.users = dict(users or {})
        self.pki_dir = pki_dir or default_pki_dir()
        self.namespace = f"urn:dem-cosim:plc:{runtime.config.name}"
        self.ns = 2
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: Server | None = None
        self._started = threading.Event()
        self._error: BaseException | None = None
        self.trust_list_active = False
        self.publish_interval_s = 0.05
        """How often tags changed outside OPC UA are pushed to subscriptions (s)."""
        self._publisher: asyncio.Task | None = None
        """Whether client certificates are checked against ``pki_dir/trusted/``."""

    # -- life cycle ------------------------------------------------------------------------------
    def start(self, timeout_s: float = 30.0) -> str:
        """Start the server thread; returns the endpoint URL once it listens."""
        self._thread = threading.Thread(target=self._thread_main, name="plc-opcua", daemon=True)
        self._thread.start()
        if not self._started.wait(timeout_s):
            raise PlcError(f"OPC UA server on {self.endpoint} did not start within {timeout_s} s")
        if self._error is not None:
            raise PlcError(
                f"OPC UA server on {self.endpoint} failed to start: {self._error}"
            ) from self._error
        return self.endpoint

    def stop(self) -> None:
        """Stop listening and end the thread."""
        loop, server = self._loop, self._server
        if loop is not None and server is not None and loop.is_running():
            if self._publisher is not None:
                loop.call_soon_threadsafe(self._publisher.cancel)
            asyncio.run_coroutine_threadsafe(server.stop(), loop).result(timeout=10)
            loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=10)
            self._thread = None

    def _thread_main(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._setup())
        except BaseException as exc:  # reported to start()'s caller, not lost in the thread
            self._error = exc
            self._started.set()
            loop.close()
            return
        self._started.set()
        loop.run_forever()
        loop.close()

    async def _setup(self) -> None:
        server = Server(user_manager=PasswordUserManager(self.users) if self.secure else None)
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name(f"dem-cosim soft-PLC {self.runtime.config.name}")
        await server.set_application_uri(self.namespace)
        if self.secure:
            await self._load_certificates(server)
            server.set_security_policy([ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt])
            server.set_identity_tokens([ua.UserNameIdentityToken])
        else:
            server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
            server.set_identity_tokens([ua.AnonymousIdentityToken])
        self.ns = await server.register_namespace(self.namespace)
        await self._build_address_space(server)
        await server.start()
        self._server = server
        self._publisher = asyncio.get_running_loop().create_task(self._publish_changes(server))

    async def _publish_changes(self, server: Server) -> None:
        """Notify subscriptions of tags the scan (or an S7 client) changed, every ``publish_interval_s``.

        Reads go through value callbacks, which asyncua does not watch, so changes made outside
        OPC UA would never reach a subscription; this task compares each subscribed tag with the
        value it last sent and feeds the monitored items' own data-change callbacks.
        """
        value_attr = ua.AttributeIds.Value
        watched = [
            (
                tag.name,
                VARIANT_TYPES[tag.datatype],
                server.iserver.aspace._nodes[ua.NodeId(tag.name, self.ns)].attributes[value_attr],
            )
            for tag in self.image.tags.values()
        ]
        last: dict[str, Any] = {}
        while True:
            await asyncio.sleep(self.publish_interval_s)
            for name, vtype, attval in watched:
                if not attval.datachange_callbacks:
                    last.pop(name, None)
                    continue
                value = self.image.read_external(name)
                if last.get(name) == value:
                    continue
                last[name] = value
                now = datetime.now(UTC)
                dv = ua.DataValue(ua.Variant(value, vtype), SourceTimestamp=now, ServerTimestamp=now)
                for handle, callback in list(attval.datachange_callbacks.items()):
                    await callback(handle, dv)

    async def _load_certificates(self, server: Server) -> None:
        self.pki_dir.mkdir(parents=True, exist_ok=True)
        key, cert = self.pki_dir / "server_key.pem", self.pki_dir / "server_cert.der"
        await setup_self_signed_certificate(
            key,
            cert,
            self.namespace,
            socket.gethostname(),
            [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH],
            {
                "countryName": "DE",
                "organizationName": "dem-cosim",
                "commonName": f"dem-cosim plc {self.runtime.config.name}",
            },
        )
        await server.load_certificate(cert)
        await server.load_private_key(key)
        trusted = self.pki_dir / "trusted"
        trusted.mkdir(exist_ok=True)
        if any(p.suffix.lower() in (".der", ".pem") for p in trusted.iterdir()):
            store = TrustStore([trusted], [])
            await store.load()
            options = CertificateValidatorOptions.TIME_RANGE | CertificateValidatorOptions.TRUSTED
            server.set_certificate_validator(
                CertificateValidator(options | CertificateValidatorOptions.PEER_CLIENT, store)
            )
            self.trust_list_active = True

    # -- address space ---------------------------------------------------------------------------
    async def _build_address_space(self, server: Server) -> None:
        ns = self.ns
        plc = await server.nodes.objects.add_object(ua.NodeId("PLC", ns), ua.QualifiedName("PLC", ns))
        folders: dict[str, Any] = {}
        for tag in self.image.tags.values():
            label = area_label(tag.key)
            if label not in folders:
                folders[label] = await plc.add_folder(ua.NodeId(label, ns), ua.QualifiedName(label, ns))
            await self._add_variable(server, folders[label], tag)
        await plc.add_method(
            ua.NodeId("Advance", ns),
            ua.QualifiedName("Advance", ns),
            uamethod(self._advance),
            [ua.VariantType.UInt32],
            [ua.VariantType.UInt32],
        )
        await plc.add_method(ua.NodeId("Run", ns), ua.QualifiedName("Run", ns), uamethod(self._run), [], [])
        await plc.add_method(
            ua.NodeId("Stop", ns), ua.QualifiedName("Stop", ns), uamethod(self._stop), [], []
        )
        for name, fn in (("SaveSnapshot", self._save_snapshot), ("RestoreSnapshot", self._restore_snapshot)):
            await plc.add_method(
                ua.NodeId(name, ns), ua.QualifiedName(name, ns), uamethod(fn), [ua.VariantType.Int16], []
            )
        if "rl.action_seq" in self.image.tags:
            await plc.add_method(
                ua.NodeId("RlStep", ns),
                ua.QualifiedName("RlStep", ns),
                uamethod(self._rl_step),
                [
                    ua.VariantType.Int32,
                    ua.VariantType.Int32,
                    ua.VariantType.Int32,
                    ua.VariantType.Float,
                    ua.VariantType.UInt32,
                ],
                [
                    ua.VariantType.Int32,
                    ua.VariantType.Float,
                    ua.VariantType.Boolean,
                    ua.VariantType.Boolean,
                    ua.VariantType.Float,
                ],
            )

    async def _add_variable(self, server: Server, folder: Any, tag: TagDef) -> None:
        vtype = VARIANT_TYPES[tag.datatype]
        node_id = ua.NodeId(tag.name, self.ns)
        value = self.image.read_external(tag.name)
        var = await folder.add_variable(
            node_id, ua.QualifiedName(tag.name, self.ns), ua.Variant(value, vtype)
        )
        if tag.description:
            await var.write_attribute(
                ua.AttributeIds.Description, ua.DataValue(ua.Variant(ua.LocalizedText(tag.description)))
            )
        if tag.writable:
            await var.set_writable(True)
        if tag.unit:
            eu = ua.EUInformation(
                NamespaceUri="http://www.opcfoundation.org/UA/units/un/cefact",
                UnitId=-1,
                DisplayName=ua.LocalizedText(tag.unit),
                Description=ua.LocalizedText(tag.unit),
            )
            await var.add_property(
                ua.NodeId(f"{tag.name}.EngineeringUnits", self.ns),
                ua.QualifiedName("EngineeringUnits", 0),
                ua.Variant(eu),
            )
        name, image = tag.name, self.image

        def read_value(_node_id: ua.NodeId, _attr: ua.AttributeIds) -> ua.DataValue:
            return ua.DataValue(ua.Variant(image.read_external(name), vtype))

        def write_value(_node: Any, _attr: ua.AttributeIds, dv: ua.DataValue) -> None:
            variant = dv.Value
            if variant is None or variant.VariantType != vtype:  # e.g. a Double written to a REAL
                raise ua.UaStatusCodeError(ua.StatusCodes.BadTypeMismatch)
            image.write_external(name, variant.Value)

        server.set_attribute_value_callback(node_id, read_value)
        server.set_attribute_value_setter(node_id, write_value)

    # -- methods (run on the server's loop thread; the scans block it, as a lock-step call should)
    def _advance(self, _parent: Any, k: int) -> ua.Variant:
        try:
            return ua.Variant(self.runtime.advance(int(k)), ua.VariantType.UInt32)
        except PlcError as exc:
            self.runtime.diagnostics.append(f"OPC UA Advance({k}) refused: {exc}")
            raise ua.UaStatusCodeError(ua.StatusCodes.BadInvalidState) from exc

    def _run(self, _parent: Any) -> None:
        self.runtime.run()
        if self.runtime.state is not CpuState.RUN:
            raise ua.UaStatusCodeError(ua.StatusCodes.BadInvalidState)

    def _save_snapshot(self, _parent: Any, slot: int) -> None:
        self.runtime.save_snapshot(int(slot))

    def _restore_snapshot(self, _parent: Any, slot: int) -> None:
        try:
            self.runtime.restore_snapshot(int(slot))
        except PlcError as exc:
            self.runtime.diagnostics.append(f"OPC UA RestoreSnapshot({slot}) refused: {exc}")
            raise ua.UaStatusCodeError(ua.StatusCodes.BadInvalidArgument) from exc

    def _stop(self, _parent: Any) -> None:
        self.runtime.stop("Stop called by an OPC UA client")

    def _rl_step(
        self, _parent: Any, command: int, seed: int, action: int, action_vec: list[float], k: int
    ) -> tuple[ua.Variant, ...]:
        image = self.image
        with image.lock:
            image["rl.command"], image["rl.seed"], image["rl.action"] = command, seed, action
            vec = list(action_vec or []) + [0.0] * 6
            image["rl.action_vec"] = vec[:6]
            image["rl.action_seq"] = int(image["rl.action_seq"]) + 1
        self._advance(_parent, k)
        with image.lock:
            n = int(image["rl.state_len"])
            out = (
                int(image["rl.state_seq"]),
                float(image["rl.reward"]),
                bool(image["rl.done"]),
                bool(image["rl.safe"]),
                list(image["rl.state"])[:n],
            )  # type: ignore[arg-type]
        return (
            ua.Variant(out[0], ua.VariantType.Int32),
            ua.Variant(out[1], ua.VariantType.Float),
            ua.Variant(out[2], ua.VariantType.Boolean),
            ua.Variant(out[3], ua.VariantType.Boolean),
            ua.Variant(out[4], ua.VariantType.Float),
        )


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]
