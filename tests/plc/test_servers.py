"""S7 and OPC UA servers over one process image: same values, refusals, CPU state, lock-step, security."""

from __future__ import annotations

import asyncio
import socket
import struct
from pathlib import Path

import pytest
import snap7
from asyncua import Client, ua
from plc.plc_support import counter_runtime
from snap7.error import S7Error
from snap7.type import Area, WordLen

from plc_emulator.errors import PlcError
from plc_emulator.host import SoftPlc
from plc_emulator.runtime import CpuState
from plc_emulator.servers.opcua import OpcUaServer
from plc_emulator.servers.s7 import PlcS7Server, cpu_state_from_szl


@pytest.fixture
def s7_pair():
    """A Counter runtime (STOP) behind an S7 server on 127.0.0.1, and a connected client."""
    rt = counter_runtime()
    server = PlcS7Server(rt)
    port = server.serve("127.0.0.1", 0)
    client = snap7.Client()
    client.connect("127.0.0.1", 0, 1, port)
    yield rt, client, port, server
    client.disconnect()
    server.stop()


def _cpu(client: snap7.Client) -> str:
    return cpu_state_from_szl(bytes(client.read_szl(0x0424, 0).Data))


def test_s7_cpu_state_follows_run_and_stop(s7_pair) -> None:
    rt, client, _, _ = s7_pair
    assert _cpu(client) == "STOP"
    client.plc_hot_start()
    assert rt.state is CpuState.RUN and _cpu(client) == "RUN"
    client.plc_stop()
    assert rt.state is CpuState.STOP and _cpu(client) == "STOP"
    rt.run()
    assert _cpu(client) == "RUN"


def test_s7_binds_loopback_only(s7_pair) -> None:
    _, _, port, server = s7_pair
    assert server.server_socket.getsockname() == ("127.0.0.1", port)
    addresses = [
        a
        for a in {i[4][0] for i in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
        if not a.startswith("127.")
    ]
    for address in addresses:  # another interface of this host must not answer
        with socket.socket() as sock, pytest.raises(OSError):
            sock.settimeout(0.5)
            sock.connect((address, port))


def test_s7_write_of_advance_runs_scans_before_the_acknowledgement(s7_pair) -> None:
    rt, client, _, _ = s7_pair
    rt.run()
    client.write_area(Area.PE, 0, 0, bytearray(struct.pack(">f", 2.25)))
    client.db_write(1, 0, bytearray(struct.pack(">i", 12)))  # sys.advance = 12
    assert struct.unpack(">i", client.db_read(10, 0, 4))[0] == 12  # count, read right after the ack
    assert struct.unpack(">f", client.read_area(Area.PA, 0, 0, 4))[0] == 4.5
    assert struct.unpack(">i", client.db_read(1, 8, 4))[0] == 12  # sys.cycle_count


@pytest.mark.parametrize(
    ("db", "start", "size", "code"),
    [(10, 0, 4, "0x03"), (10, 2, 4, "0x03"), (10, 12, 8, "0x05"), (11, 0, 4, "0x0a"), (1, 6, 1, "0x03")],
)
def test_s7_refuses_read_only_tags_and_unknown_areas_whole(s7_pair, db, start, size, code) -> None:
    rt, client, _, _ = s7_pair
    before = {k: bytes(v) for k, v in rt.image.areas.items()}
    with pytest.raises(S7Error, match=code):
        client.db_write(db, start, bytearray(b"\x11" * size))
    assert {k: bytes(v) for k, v in rt.image.areas.items()} == before  # nothing was written


def test_s7_reads_outside_areas_fail(s7_pair) -> None:
    _, client, _, _ = s7_pair
    with pytest.raises(S7Error, match="0x0a"):
        client.db_read(99, 0, 4)
    with pytest.raises(S7Error, match="0x05"):
        client.db_read(10, 10, 64)


def test_s7_bit_write_changes_only_its_bit(s7_pair) -> None:
    rt, client, _, _ = s7_pair
    rt.image.areas[("DB", 10)][8] = 0b1010_0000
    client.write_area(Area.DB, 10, 8 * 8 + 0, bytearray([1]), WordLen.Bit)
    assert rt.image.areas[("DB", 10)][8] == 0b1010_0001 and rt.image["fail"] is True


def _opcua(coro_factory):
    return asyncio.run(coro_factory())


def test_s7_and_opcua_clients_see_the_same_memory(grid_plc: SoftPlc) -> None:
    host, port = grid_plc.s7_address
    s7 = snap7.Client()
    s7.connect(host, 0, 1, port)
    ns_uri = f"urn:dem-cosim:plc:{grid_plc.runtime.config.name}"

    async def check() -> None:
        async with Client(grid_plc.opcua_endpoint) as client:
            ns = await client.get_namespace_index(ns_uri)
            node = lambda name: client.get_node(ua.NodeId(name, ns))  # noqa: E731
            await node("rl.seed").write_value(ua.Variant(-424242, ua.VariantType.Int32))
            assert struct.unpack(">i", s7.db_read(100, 12, 4))[0] == -424242
            s7.db_write(100, 20, bytearray(struct.pack(">6f", 1.5, -2.0, 0.25, 0, 0, 7.75)))
            assert await node("rl.action_vec").read_value() == [1.5, -2.0, 0.25, 0.0, 0.0, 7.75]
            # lock-step over OPC UA, seen over S7
            before = struct.unpack(">i", s7.db_read(1, 8, 4))[0]
            plc = client.get_node(ua.NodeId("PLC", ns))
            after = await plc.call_method(ua.NodeId("Advance", ns), ua.Variant(3, ua.VariantType.UInt32))
            assert after == before + 3 == struct.unpack(">i", s7.db_read(1, 8, 4))[0]
            assert await node("sys.cycle_count").read_value() == after

    try:
        _opcua(check)
    finally:
        s7.disconnect()


def test_opcua_refuses_read_only_tags_and_wrong_types(grid_plc: SoftPlc) -> None:
    async def check() -> None:
        async with Client(grid_plc.opcua_endpoint) as client:
            ns = await client.get_namespace_index(f"urn:dem-cosim:plc:{grid_plc.runtime.config.name}")
            state_seq = client.get_node(ua.NodeId("rl.state_seq", ns))
            with pytest.raises(ua.UaStatusCodeError, match="BadUserAccessDenied"):
                await state_seq.write_value(ua.Variant(5, ua.VariantType.Int32))
            seed = client.get_node(ua.NodeId("rl.seed", ns))
            with pytest.raises(ua.UaStatusCodeError, match="BadTypeMismatch"):
                await seed.write_value(ua.Variant(5.0, ua.VariantType.Double))
            assert ua.AccessLevel.CurrentWrite not in await state_seq.get_access_level()
            assert ua.AccessLevel.CurrentWrite in await seed.get_access_level()
            units = await client.get_node(ua.NodeId("rl.state.EngineeringUnits", ns)).read_value()
            assert units.DisplayName.Text == "element"

    _opcua(check)


def test_opcua_rl_step_method_is_one_call_per_agent_step(grid_plc: SoftPlc) -> None:
    async def check() -> list:
        async with Client(grid_plc.opcua_endpoint) as client:
            ns = await client.get_namespace_index(f"urn:dem-cosim:plc:{grid_plc.runtime.config.name}")
            plc = client.get_node(ua.NodeId("PLC", ns))

            async def step(command: int, action: int, seed: int = 0) -> list:
                return await plc.call_method(
                    ua.NodeId("RlStep", ns),
                    ua.Variant(command, ua.VariantType.Int32),
                    ua.Variant(seed, ua.VariantType.Int32),
                    ua.Variant(action, ua.VariantType.Int32),
                    ua.Variant([0.0] * 6, ua.VariantType.Float),
                    ua.Variant(1, ua.VariantType.UInt32),
                )

            first = await step(2, 0, seed=11)
            moved = await step(1, 0)
            return [first, moved]

    first, moved = _opcua(check)
    assert first[2] is False and len(first[4]) == 3
    assert moved[0] == first[0] + 1  # state_seq follows action_seq
    # action 0 is +x; a delayed action would repeat the previous one, which is +x after a reset too
    assert [b - a for a, b in zip(first[4], moved[4], strict=True)] == [1.0, 0.0, 0.0]


def test_opcua_beyond_loopback_needs_users() -> None:
    rt = counter_runtime()
    with pytest.raises(PlcError, match="no user is configured"):
        OpcUaServer(rt, "opc.tcp://0.0.0.0:4840")
    assert OpcUaServer(rt, "opc.tcp://0.0.0.0:4840", users={"op": "pw"}).secure
    assert not OpcUaServer(rt, "opc.tcp://127.0.0.1:4840").secure


def test_opcua_security_refuses_anonymous_and_wrong_passwords(tmp_path: Path, client_certs: Path) -> None:
    rt = counter_runtime()
    rt.run()
    server = OpcUaServer(
        rt,
        "opc.tcp://127.0.0.1:0",
        security="sign_encrypt",
        users={"op": "s3cret"},
        pki_dir=tmp_path / "server",
    )
    url = server.start()
    assert (tmp_path / "server" / "server_cert.der").is_file()  # created at first start

    async def attempt(user: str | None, password: str | None, secure: bool = True) -> int | None:
        key, cert = client_certs / "ours.pem", client_certs / "ours.der"
        client = Client(url)
        if secure:
            await client.set_security_string(f"Basic256Sha256,SignAndEncrypt,{cert},{key}")
        if user:
            client.set_user(user)
            client.set_password(password)
        try:
            await client.connect()
        except Exception:  # the refusal: BadIdentityTokenRejected, BadUserAccessDenied, no endpoint
            return None
        try:
            return await client.get_node(ua.NodeId("sys.cycle_count", server.ns)).read_value()
        finally:
            await client.disconnect()

    try:
        assert asyncio.run(attempt(None, None)) is None
        assert asyncio.run(attempt("op", "wrong")) is None
        assert asyncio.run(attempt("op", "s3cret", secure=False)) is None  # no unsecured endpoint
        assert asyncio.run(attempt("op", "s3cret")) == 0
    finally:
        server.stop()


def _multi_write_pdu(client: snap7.Client, items: list[tuple[int, int, int, bytes]]) -> bytes:
    """A raw S7 write request with several items (area, db, start byte, data), as HMIs send them."""
    params = bytes((0x05, len(items)))
    data = b""
    for i, (area, db, start, payload) in enumerate(items):
        params += struct.pack(">BBBBHHB", 0x12, 0x0A, 0x10, 0x02, len(payload), db, area)
        params += (start * 8).to_bytes(3, "big")
        data += struct.pack(">BBH", 0x00, 0x04, len(payload) * 8) + payload
        if len(payload) % 2 and i < len(items) - 1:
            data += b"\x00"
    seq = client.protocol._next_sequence()
    return struct.pack(">BBHHHH", 0x32, 0x01, 0, seq, len(params), len(data)) + params + data


def test_s7_multi_item_write_applies_every_item_before_the_hooks(s7_pair) -> None:
    rt, client, _, _ = s7_pair
    rt.run()
    items = [
        (0x81, 0, 0, struct.pack(">f", 1.25)),  # %ID0 inp
        (0x84, 10, 0, b"\x00\x00\x00\x05"),  # DB10.DBD0 count: read-only, refused alone
        (0x84, 1, 0, struct.pack(">i", 4)),  # sys.advance = 4, after the input
        (0x84, 77, 0, b"\x01"),  # no DB77
    ]
    response = client._send_receive(_multi_write_pdu(client, items))
    assert list(response["raw_data"]) == [0xFF, 0x03, 0xFF, 0x0A]
    assert rt.cycle_count == 4 and rt.image["count"] == 4  # the refused item did not land
    assert rt.image["out"] == 2.5  # the scans saw the input written in the same PDU


def test_opcua_trust_list_admits_only_listed_client_certificates(tmp_path: Path, client_certs: Path) -> None:
    import shutil

    (tmp_path / "server" / "trusted").mkdir(parents=True)
    shutil.copy(client_certs / "other.der", tmp_path / "server" / "trusted" / "other.der")
    rt = counter_runtime()
    server = OpcUaServer(
        rt, "opc.tcp://127.0.0.1:0", security="sign_encrypt", users={"op": "pw"}, pki_dir=tmp_path / "server"
    )
    url = server.start()

    async def connect(name: str) -> bool:
        client = Client(url)
        await client.set_security_string(
            f"Basic256Sha256,SignAndEncrypt,{client_certs / name}.der,{client_certs / name}.pem"
        )
        client.set_user("op")
        client.set_password("pw")
        try:
            await client.connect()
        except Exception:  # BadCertificateUntrusted, or the channel closed on it
            return False
        await client.disconnect()
        return True

    try:
        assert server.trust_list_active
        assert asyncio.run(connect("ours")) is False  # right password, untrusted certificate
        assert asyncio.run(connect("other")) is True
    finally:
        server.stop()


def test_opcua_subscriptions_see_changes_made_over_s7(grid_plc: SoftPlc) -> None:
    host, port = grid_plc.s7_address
    s7 = snap7.Client()
    s7.connect(host, 0, 1, port)

    class Handler:
        def __init__(self) -> None:
            self.values: list[int] = []

        def datachange_notification(self, node, value, data) -> None:  # asyncua's handler protocol
            self.values.append(value)

    async def check() -> list[int]:
        async with Client(grid_plc.opcua_endpoint) as client:
            ns = await client.get_namespace_index(f"urn:dem-cosim:plc:{grid_plc.runtime.config.name}")
            handler = Handler()
            sub = await client.create_subscription(20, handler)
            await sub.subscribe_data_change(client.get_node(ua.NodeId("sys.cycle_count", ns)))
            await asyncio.sleep(0.3)
            first = struct.unpack(">i", s7.db_read(1, 8, 4))[0]
            s7.db_write(1, 0, bytearray(struct.pack(">i", 9)))  # 9 scans over S7
            for _ in range(100):
                await asyncio.sleep(0.02)
                if handler.values and handler.values[-1] == first + 9:
                    break
            await sub.delete()
            return [first, *handler.values]

    try:
        first, *seen = _opcua(check)
    finally:
        s7.disconnect()
    assert seen[0] == first and seen[-1] == first + 9
