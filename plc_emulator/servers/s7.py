"""S7 (ISO-on-TCP, port 102) server over the process image, on python-snap7 3.3's pure-Python server.

What python-snap7 3.3 really does, and what this subclass adds (the issue's advice was written
for the ctypes 1.x/2.x wrapper):

- ``register_area(area, index, bytearray)`` keeps the bytearray itself (no ctypes copy), so we
  register the image's own buffers and the scan and clients share one memory. The library makes
  one ``threading.Lock`` per area and takes it around every read and write; we replace these with
  the image's single re-entrant lock, which the runtime holds for a whole scan: a client sees
  the image before or after a scan, never in the middle.
- ``start_to(ip, port)`` binds one interface (``start`` binds 0.0.0.0); we default to 127.0.0.1,
  and port 0 picks a free port (read it back from ``port``).
- Reads outside the registered areas already fail per item (0x0A object does not exist, 0x05
  invalid address). Writes did not: a write past the end of an area was partly applied before
  it failed, and a BIT write replaced the whole byte. Here every write is checked first and
  refused whole with the S7 item code 0x0A, 0x05, or 0x03 (access not allowed) when it would
  touch a read-only tag of the tag table; BIT writes change only their bit.
- After a write, the image's write hooks run before the acknowledgement is sent: writing k to
  ``sys.advance`` (or the RL block's ``advance``) in virtual time runs k scans first, so one S7
  write carries an action and the step, and the next read sees its result.
- Multi-item writes (one PDU, several address items, as HMIs and ``writeMultiVars`` send them)
  were parsed for their first item only; here every item is written, with a return code each,
  and the hooks run after the last item. (python-snap7's ``write_multi_vars`` itself sends one
  request per item.)
- The CPU state follows the runtime: SZL 0x0424 reports RUN (0x08) or STOP (0x04) at record
  byte 3 as a real S7 does (the library had no 0x0424), and PLC STOP / hot or cold start
  requests stop and start the runtime. python-snap7's ``Client.get_cpu_state`` does not ask the
  server (it always answers Run); read SZL 0x0424 instead (``cpu_state_from_szl``).
- The library queues an event object per read and write and logs each at INFO; both are off by
  default here (``events=False``), as they cost more than the request itself.
"""

from __future__ import annotations

import socket
import struct
from typing import Any

from snap7.datatypes import S7Area, S7WordLen
from snap7.server import Server
from snap7.type import SrvArea

from plc_emulator.errors import PlcError
from plc_emulator.image import AreaKey
from plc_emulator.runtime import CpuState, PlcRuntime

_WIRE_TO_KEY = {S7Area.PE: "I", S7Area.PA: "Q", S7Area.MK: "M", S7Area.DB: "DB"}
_KEY_TO_SRV = {"I": SrvArea.PE, "Q": SrvArea.PA, "M": SrvArea.MK, "DB": SrvArea.DB}
RC_ACCESS_DENIED, RC_INVALID_ADDRESS, RC_NO_OBJECT = 0x03, 0x05, 0x0A


def cpu_state_from_szl(szl_data: bytes | bytearray) -> str:
    """``RUN``, ``STOP`` or ``UNKNOWN`` from ``Client.read_szl(0x0424).Data``.

    python-snap7 3.3 keeps the list header (LengthDR, N_DR: 4 bytes) in ``Data``, so the
    record's byte 3 (bzu_id, current mode in the low nibble) is ``Data[7]``.
    """
    mode = szl_data[7] & 0x0F if len(szl_data) > 7 else 0
    return {0x08: "RUN", 0x04: "STOP"}.get(mode, "UNKNOWN")


class PlcS7Server(Server):
    """A python-snap7 server whose areas are the runtime's process image."""

    def __init__(self, runtime: PlcRuntime, events: bool = False, max_clients: int = 16):
        super().__init__(log=False, max_clients=max_clients)
        self.runtime = runtime
        self.image = runtime.image
        self._events = events
        for key in self.image.areas:
            self.register_area(_KEY_TO_SRV[key[0]], key[1], self.image.external_buffer(key))
        for area_key in self.area_locks:
            self.area_locks[area_key] = self.image.lock  # type: ignore[assignment]
        runtime.state_listeners.append(self._follow_cpu)
        self._follow_cpu(runtime.state)

    def _follow_cpu(self, state: CpuState) -> None:
        self.cpu_state = 8 if state is CpuState.RUN else 4  # type: ignore[assignment]

    # -- listening ---------------------------------------------------------------------------
    def serve(self, host: str = "127.0.0.1", port: int = 102) -> int:
        """Listen on ``host:port`` (port 0: any free port); returns the port."""
        try:
            self.start_to(host, port)
        except Exception as exc:  # snap7 raises S7ConnectionError; say what to do
            raise PlcError(
                f"S7 server cannot listen on {host}:{port} ({exc}); ports below 1024 need "
                f"root, so use e.g. --s7 127.0.0.1:1102, or free the port"
            ) from exc
        assert self.server_socket is not None
        self.port = self.server_socket.getsockname()[1]
        self._follow_cpu(self.runtime.state)  # start() sets RUN regardless of the runtime
        return self.port

    def _emit_event(self, code: int, *args: Any, **kwargs: Any) -> None:
        if self._events:
            super()._emit_event(code, *args, **kwargs)

    # -- CPU state -----------------------------------------------------------------------------
    def _get_szl_data(self, szl_id: int, szl_index: int) -> bytes | None:
        if szl_id == 0x0424:
            record = bytearray(20)
            record[0:4] = bytes((0x51, 0x44, 0xFF, 0x08 if self.runtime.state is CpuState.RUN else 0x04))
            return struct.pack(">HH", len(record), 1) + bytes(record)
        return super()._get_szl_data(szl_id, szl_index)

    def _handle_plc_stop(self, request: dict[str, Any], client_address: tuple[str, int]) -> bytes:
        self.runtime.stop(f"PLC STOP requested by S7 client {client_address[0]}")
        response = super()._handle_plc_stop(request, client_address)
        self._follow_cpu(self.runtime.state)
        return response

    def _handle_plc_control(self, request: dict[str, Any], client_address: tuple[str, int]) -> bytes:
        params = request.get("parameters", {})
        starting = "restart_type" in params or params.get("pi_service") == b"P_PROGRAM"
        response = super()._handle_plc_control(request, client_address)
        if starting:
            self.runtime.run()
        self._follow_cpu(self.runtime.state)
        return response

    # -- writes --------------------------------------------------------------------------------
    def _parse_address_specification(self, addr_spec: bytes) -> dict[str, Any]:
        parsed = super()._parse_address_specification(addr_spec)
        if parsed and len(addr_spec) >= 12:
            parsed["bit"] = int.from_bytes(addr_spec[9:12], "big") % 8
        return parsed

    def _parse_data_section(self, data_section: bytes) -> dict[str, Any]:
        parsed = super()._parse_data_section(data_section)
        parsed["raw_section"] = bytes(data_section)  # multi-item writes need every item, not the first
        return parsed

    def _write_items(self, request: dict[str, Any]) -> list[tuple[dict[str, Any], bytes]] | None:
        """(address spec, data) of every item of a write request; None if it cannot be parsed."""
        raw_params = request.get("raw_parameters", b"")
        raw_data = (request.get("data") or {}).get("raw_section", b"")
        count = raw_params[1] if len(raw_params) >= 2 else 0
        items, pos = [], 0
        for i in range(count):
            spec = self._parse_address_specification(raw_params[2 + 12 * i : 14 + 12 * i])
            if not spec or pos + 4 > len(raw_data):
                return None
            transport, length = raw_data[pos + 1], struct.unpack(">H", raw_data[pos + 2 : pos + 4])[0]
            nbytes = length if transport in (0x07, 0x09) else (length + 7) // 8  # bytes or bits on the wire
            items.append((spec, raw_data[pos + 4 : pos + 4 + nbytes]))
            pos += 4 + nbytes + (nbytes % 2 if i < count - 1 else 0)  # odd items are padded
        return items if items else None

    def _handle_write_area(self, request: dict[str, Any], client_address: tuple[str, int]) -> bytes:
        """Write every item (checked first, refused whole per item), then run the image's hooks.

        Items are applied in order and the hooks run after the last one, so one PDU can carry
        an action in DB100 and ``sys.advance`` in DB1: the scans see the action.
        """
        items = self._write_items(request)
        if items is None:
            return super()._handle_write_area(request, client_address)
        codes, written = [], []
        for spec, data in items:
            if spec.get("area") not in _WIRE_TO_KEY or not data:
                codes.append(RC_NO_OBJECT)
                continue
            key: AreaKey = (
                _WIRE_TO_KEY[spec["area"]],
                int(spec["db_number"]) if spec["area"] == S7Area.DB else 0,
            )
            start, is_bit = int(spec["start"]), spec.get("word_len") == S7WordLen.BIT
            nbytes = 1 if is_bit else len(data)
            code = self._check_write(key, start, nbytes, spec.get("bit") if is_bit else None)
            if code is None:
                buf = self.image.external_buffer(key)
                with self.image.lock:
                    if is_bit:
                        mask = 1 << int(spec.get("bit", 0))
                        buf[start] = (buf[start] | mask) if data[0] & 1 else (buf[start] & ~mask)
                    else:
                        buf[start : start + nbytes] = data
                written.append((key, start, nbytes))
                code = 0xFF
            codes.append(code)
        for key, start, nbytes in written:
            self.image.external_write_done(key, start, nbytes)
        return self._write_reply(request, codes)

    def _check_write(self, key: AreaKey, start: int, nbytes: int, bit: int | None) -> int | None:
        if key not in self.image.areas:
            return RC_NO_OBJECT
        if start < 0 or start + nbytes > len(self.image.areas[key]):
            return RC_INVALID_ADDRESS
        if self.image.read_only_overlap(key, start, nbytes, bit) is not None:
            return RC_ACCESS_DENIED
        return None

    def _write_reply(self, request: dict[str, Any], return_codes: list[int]) -> bytes:
        n = len(return_codes)
        header = struct.pack(">BBHHHHBB", 0x32, 0x03, 0, request["sequence"], 2, n, 0, 0)
        return header + bytes((0x05, n, *return_codes))  # WRITE_AREA, item count, a code per item


def host_is_loopback(host: str) -> bool:
    """Whether ``host`` resolves to a loopback address only (127.0.0.0/8 or ::1)."""
    try:
        infos = socket.getaddrinfo(host, None)
    except socket.gaierror:
        return False
    return all(info[4][0].startswith("127.") or info[4][0] == "::1" for info in infos)
