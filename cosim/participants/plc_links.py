"""The PLC participant's wire side: request plans over the tag table, S7 and OPC UA client links.

``plan`` groups tags into as few requests as possible; ``S7Link`` and ``OpcUaLink`` hold the
client-library calls (python-snap7, asyncua's sync wrapper), so ``cosim.participants.plc``
reads as the participant contract and nothing else. Errors propagate as the libraries raise
them; the participant's ``_call`` turns them into ``ParticipantError``.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from plc_emulator.image import TagDef, make_codec

_MERGE_GAP = 32  # bytes: output tags closer than this are read in one request


@dataclass
class Range:
    """One request's worth of bytes in one area, with the tags decoded from or encoded into it."""

    key: tuple[str, int]
    start: int
    size: int
    tags: list[tuple[str, TagDef]]  # (scenario variable, tag)
    buf: bytearray
    codecs: dict[str, tuple[Callable[[], Any], Callable[[Any], None]]]
    bit: int | None = None  # a BOOL written as an S7 BIT item
    written: bool = False


def plan(items: list[tuple[str, TagDef]], for_write: bool) -> list[Range]:
    """Group tags into requests: reads merge nearby tags, writes only exactly adjacent ones."""
    ranges: list[Range] = []
    for var, tag in sorted(items, key=lambda it: (it[1].key, it[1].offset, it[1].bit)):
        last = ranges[-1] if ranges else None
        bit = tag.bit if (for_write and tag.datatype == "BOOL") else None
        gap_ok = (
            last is not None
            and last.key == tag.key
            and last.bit is None
            and bit is None
            and (
                tag.offset == last.start + last.size
                if for_write
                else tag.offset <= last.start + last.size + _MERGE_GAP
            )
        )
        if gap_ok and last is not None:
            last.size = max(last.size, tag.offset + tag.size - last.start)
            last.tags.append((var, tag))
        else:
            ranges.append(Range(tag.key, tag.offset, tag.size, [(var, tag)], bytearray(), {}, bit))
    for r in ranges:
        r.buf = bytearray(r.size)
        r.codecs = {var: make_codec(replace(tag, offset=tag.offset - r.start), r.buf) for var, tag in r.tags}
    return ranges


class S7Link:
    """python-snap7 client calls for the participant."""

    def __init__(self, host: str, port: int, rack: int, slot: int, system_db: int):
        import snap7
        from snap7.type import Area, WordLen

        self._area = {"I": Area.PE, "Q": Area.PA, "M": Area.MK, "DB": Area.DB}
        self._bit = WordLen.Bit
        self.client = snap7.Client()
        self.client.connect(host, rack, slot, port)
        self.system_db = system_db

    def exchange_write(self, ranges: list[Range], advance_k: int | None) -> None:
        """Write ``ranges`` and then, if given, k to ``sys.advance``, in ONE S7 request.

        python-snap7 3.3's ``write_multi_vars`` sends one request per item, so the multi-item
        PDU is built here (S7 WRITE_AREA with n items) and sent through the client's own
        request/response exchange; the PLC applies the items in order, so the scans that the
        advance item triggers see the inputs.
        """
        items = [(self._area[r.key[0]], r.key[1], r.start, r.bit, bytes(r.buf)) for r in ranges]
        if advance_k is not None:
            items.append((self._area["DB"], self.system_db, 0, None, struct.pack(">i", advance_k)))
        self.write_items(items)

    def write_items(self, items: list[tuple[Any, int, int, int | None, bytes]]) -> None:
        """Write (area, db, start, bit or None, data) items in one request, in order."""
        if not items:
            return
        if len(items) == 1:
            area, db, start, bit, data = items[0]
            if bit is None:
                self.client.write_area(area, db, start, bytearray(data))
            else:
                self.client.write_area(area, db, start * 8 + bit, bytearray([data[0] >> bit & 1]), self._bit)
            return
        response = self.client._send_receive(self._multi_write_pdu(items))
        codes = list(response.get("raw_data", b""))
        bad = [(i, c) for i, c in enumerate(codes) if c != 0xFF]
        if len(codes) != len(items) or bad:
            from snap7.s7protocol import get_return_code_description

            what = ", ".join(f"item {i}: {get_return_code_description(c)} (0x{c:02x})" for i, c in bad)
            raise RuntimeError(
                f"multi-item write refused: {what or f'{len(codes)} codes for {len(items)} items'}"
            )

    def _multi_write_pdu(self, items: list[tuple[Any, int, int, int | None, bytes]]) -> bytes:
        params, data = bytes((0x05, len(items))), b""
        for i, (area, db, start, bit, payload) in enumerate(items):
            if bit is None:  # transport BYTE, length in bits
                params += struct.pack(">BBBBHHB", 0x12, 0x0A, 0x10, 0x02, len(payload), db, int(area))
                params += (start * 8).to_bytes(3, "big")
                data += struct.pack(">BBH", 0x00, 0x04, len(payload) * 8) + payload
                odd = len(payload) % 2
            else:  # transport BIT, one bit
                params += struct.pack(">BBBBHHB", 0x12, 0x0A, 0x10, 0x01, 1, db, int(area))
                params += (start * 8 + bit).to_bytes(3, "big")
                data += struct.pack(">BBHB", 0x00, 0x03, 1, payload[0] >> bit & 1)
                odd = 1
            if odd and i < len(items) - 1:
                data += b"\x00"
        seq = self.client.protocol._next_sequence()
        return struct.pack(">BBHHHH", 0x32, 0x01, 0, seq, len(params), len(data)) + params + data

    def read(self, ranges: list[Range]) -> None:
        """Read ``ranges`` (one multi-item read request when there are several)."""
        if len(ranges) == 1:
            r = ranges[0]
            r.buf[:] = self.client.read_area(self._area[r.key[0]], r.key[1], r.start, r.size)
            return
        specs = [
            {"area": self._area[r.key[0]], "db_number": r.key[1], "start": r.start, "size": r.size}
            for r in ranges
        ]
        _, results = self.client.read_multi_vars(specs)
        for r, data in zip(ranges, results, strict=True):
            r.buf[:] = data

    def advance(self, k: int) -> int:
        self.exchange_write([], k)
        return struct.unpack(">i", self.client.db_read(self.system_db, 8, 4))[0]

    def command(self, value: int) -> None:
        """Write ``sys.command`` (a soft-PLC's RUN/STOP/restart word)."""
        self.write_items([(self._area["DB"], self.system_db, 4, None, struct.pack(">h", value))])

    def snapshot(self, command: str, slot: int) -> int:
        """Save (sys.command 5) or restore (6) the PLC's snapshot ``slot``; returns the cycle count after."""
        cmd = 5 if command == "save" else 6
        db = self._area["DB"]
        self.write_items(
            [
                (db, self.system_db, 38, None, struct.pack(">h", slot)),
                (db, self.system_db, 4, None, struct.pack(">h", cmd)),
            ]
        )
        return struct.unpack(">i", self.client.db_read(self.system_db, 8, 4))[0]

    def has_virtual_clock(self) -> bool:
        """Whether the PLC offers lock-step (a soft-PLC's system block says so; a real CPU has none)."""
        return bool(self.client.db_read(self.system_db, 7, 1)[0] & 1)

    def cpu_state(self) -> str:
        from plc_emulator.servers.s7 import cpu_state_from_szl

        return cpu_state_from_szl(bytes(self.client.read_szl(0x0424, 0).Data))

    def close(self) -> None:
        self.client.disconnect()


class OpcUaLink:
    """asyncua (sync wrapper) client calls for the participant."""

    def __init__(self, url: str, namespace: str, user: str | None, password: str | None, timeout_s: float):
        from asyncua import sync, ua

        self.ua = ua
        self.client = sync.Client(url, timeout=timeout_s)
        if user:
            self.client.set_user(user)
            self.client.set_password(password or "")
        self.client.connect()
        self.ns = self.client.get_namespace_index(namespace)
        self.plc = self.client.get_node(ua.NodeId("PLC", self.ns))

    def node(self, name: str) -> Any:
        return self.client.get_node(self.ua.NodeId(name, self.ns))

    def write_values(self, nodes: list[Any], variants: list[Any]) -> None:
        self.client.write_values(nodes, variants)

    def read_values(self, nodes: list[Any]) -> list[Any]:
        return self.client.read_values(nodes)

    def advance(self, k: int) -> int:
        return int(
            self.plc.call_method(
                self.ua.NodeId("Advance", self.ns), self.ua.Variant(k, self.ua.VariantType.UInt32)
            )
        )

    def command(self, value: int) -> None:
        """Write ``sys.command``."""
        self.node("sys.command").write_value(self.ua.Variant(value, self.ua.VariantType.Int16))

    def snapshot(self, command: str, slot: int) -> int:
        """Save or restore the PLC's snapshot ``slot`` (OPC UA methods); returns the cycle count after."""
        method = "SaveSnapshot" if command == "save" else "RestoreSnapshot"
        self.plc.call_method(
            self.ua.NodeId(method, self.ns), self.ua.Variant(slot, self.ua.VariantType.Int16)
        )
        return int(self.node("sys.cycle_count").read_value())

    def has_virtual_clock(self) -> bool:
        """Whether the PLC offers lock-step."""
        return bool(self.node("sys.virtual_clock").read_value())

    def cpu_state(self) -> str:
        return "RUN" if int(self.node("sys.cpu_state").read_value()) == 1 else "STOP"

    def close(self) -> None:
        self.client.disconnect()
