"""The process image: I, Q, M and data blocks as ``bytearray``s, with typed tags by name.

Addresses are Siemens/PLC4X syntax parsed by python-snap7's ``parse_tag``
(``DB10.DBD4:REAL``, ``DB10.DBX0.3:BOOL``, ``MW20:WORD``, ``DB100.DBD56:REAL[8]``); a leading
``%`` is accepted and a bare bit address (``%I0.0``) is a BOOL. Values are big-endian as on
the wire. TIME is stored as a DINT of milliseconds (the S7 encoding) and read and written in
seconds (SI inside the code).

The tag codecs are precompiled ``struct.Struct`` objects rather than ``snap7.util`` getters:
they produce the same bytes (the tests compare them with ``snap7.util``) at a fraction of the
cost, which matters when a scan cycle touches a hundred tags.

Memory seen by clients: the S7 and OPC UA servers share these very bytearrays. Inputs have
two buffers: ``peripheral_inputs`` is what the outside (a simulation, a client) writes, and
the I image is copied from it at the start of each scan, so inputs are frozen during a cycle.
One re-entrant lock (``lock``) guards every area; the runtime holds it for a whole scan.
"""

from __future__ import annotations

import difflib
import struct
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Literal

from snap7.tags import parse_tag
from snap7.type import Area

from plc_emulator.errors import PlcConfigError, PlcError

AreaKey = tuple[str, int]
"""("I", 0), ("Q", 0), ("M", 0) or ("DB", number)."""
TagValue = float | int | bool | list[float] | list[int] | list[bool]
Access = Literal["read", "readwrite"]

_AREA_NAMES = {Area.PE: "I", Area.PA: "Q", Area.MK: "M", Area.DB: "DB"}
# struct format, element size in bytes, value kind ("bool", "int", "float", "time")
_CODECS: dict[str, tuple[str, int, str]] = {
    "BOOL": ("", 1, "bool"),
    "BYTE": (">B", 1, "int"),
    "USINT": (">B", 1, "int"),
    "SINT": (">b", 1, "int"),
    "WORD": (">H", 2, "int"),
    "UINT": (">H", 2, "int"),
    "INT": (">h", 2, "int"),
    "DWORD": (">I", 4, "int"),
    "UDINT": (">I", 4, "int"),
    "DINT": (">i", 4, "int"),
    "REAL": (">f", 4, "float"),
    "LREAL": (">d", 8, "float"),
    "TIME": (">i", 4, "time"),
}
SUPPORTED_TYPES = tuple(_CODECS)


def parse_address(address: str) -> tuple[str, int, int, int, str, int]:
    """Parse ``DB10.DBD4:REAL`` or ``%I0.0`` into (area, db, byte offset, bit, type, count)."""
    text = address.strip().lstrip("%")
    if ":" not in text and "," not in text and "." in text and text[:1] in "IQMEA" and text[1:2].isdigit():
        text += ":BOOL"  # a bare bit address such as %I0.0
    try:
        tag = parse_tag(text, strict=False)
    except ValueError as exc:
        raise PlcError(
            f"address {address!r}: {exc}; write e.g. "
            "'DB10.DBD4:REAL', 'DB10.DBX0.3:BOOL', '%I0.0', 'MW20:WORD'"
        ) from exc
    area = _AREA_NAMES.get(tag.area)
    if area is None:
        raise PlcError(f"address {address!r}: area {tag.area!r} is not supported (use I, Q, M or DBn)")
    dtype = tag.datatype.upper()
    if dtype not in _CODECS:
        raise PlcError(
            f"address {address!r}: type {dtype} is not supported (supported: {', '.join(_CODECS)})"
        )
    return area, tag.db_number if area == "DB" else 0, tag.byte_offset, tag.bit, dtype, tag.count


def area_label(key: AreaKey) -> str:
    """``DB10``, ``I``, ``Q`` or ``M``: how an area is written in addresses and messages."""
    return f"DB{key[1]}" if key[0] == "DB" else key[0]


@dataclass(frozen=True)
class TagDef:
    """One entry of the tag table: a typed value at an address, with access and unit."""

    name: str
    address: str
    area: str
    db: int
    offset: int
    """Byte offset within the area."""
    bit: int
    datatype: str
    count: int = 1
    """Array length; 1 is a scalar."""
    access: Access = "readwrite"
    """What clients may do; the PLC program may always write."""
    unit: str | None = None
    description: str = ""
    retain: bool = False
    """Keeps its value across a warm restart (STOP -> RUN) and, with a retain file, across processes."""
    initial: TagValue | None = None
    trigger: str | None = None
    """A runtime action run after a client writes this tag (``advance``: lock-step cycles)."""

    @classmethod
    def from_address(cls, name: str, address: str, **kwargs: object) -> TagDef:
        """Build a tag from its address string (raises ``PlcError`` on a bad address)."""
        area, db, offset, bit, dtype, count = parse_address(address)
        return cls(
            name=name,
            address=address,
            area=area,
            db=db,
            offset=offset,
            bit=bit,
            datatype=dtype,
            count=count,
            **kwargs,
        )  # type: ignore[arg-type]

    @property
    def key(self) -> AreaKey:
        """The area this tag lives in."""
        return (self.area, self.db)

    @property
    def size(self) -> int:
        """Bytes covered (a BOOL covers its byte)."""
        return _CODECS[self.datatype][1] * self.count if self.datatype != "BOOL" else 1

    @property
    def kind(self) -> str:
        """``bool``, ``int``, ``float`` or ``time`` (seconds)."""
        return _CODECS[self.datatype][2]

    @property
    def writable(self) -> bool:
        """Whether clients may write it."""
        return self.access == "readwrite"


def make_codec(tag: TagDef, buf: bytearray) -> tuple[Callable[[], TagValue], Callable[[TagValue], None]]:
    """Getter and setter closures bound to ``buf`` (the fast path of every tag access)."""
    off, n = tag.offset, tag.count
    if tag.datatype == "BOOL":
        byte_i, mask = off, 1 << tag.bit
        if n != 1:
            raise PlcError(
                f"tag '{tag.name}' ({tag.address}): BOOL arrays are not supported; declare single bits"
            )

        def get_bool() -> bool:
            return bool(buf[byte_i] & mask)

        def set_bool(value: TagValue) -> None:
            buf[byte_i] = (buf[byte_i] | mask) if value else (buf[byte_i] & ~mask)

        return get_bool, set_bool
    fmt, size, kind = _CODECS[tag.datatype]
    st = struct.Struct(">" + fmt[1] * n)
    to_wire: Callable[[TagValue], object]
    if kind == "time":
        scale_get, to_wire = 1e-3, lambda v: int(round(float(v) * 1e3))  # type: ignore[arg-type]
    elif kind == "float":
        scale_get, to_wire = 1.0, float  # type: ignore[assignment]
    else:
        scale_get, to_wire = 1.0, int  # type: ignore[assignment]
    unpack_from, pack_into = st.unpack_from, st.pack_into
    if n == 1:
        if kind == "time":

            def get_one() -> TagValue:
                return unpack_from(buf, off)[0] * scale_get
        else:

            def get_one() -> TagValue:
                return unpack_from(buf, off)[0]

        def set_one(value: TagValue) -> None:
            pack_into(buf, off, to_wire(value))

        return get_one, set_one

    def get_many() -> TagValue:
        values = unpack_from(buf, off)
        return [v * scale_get for v in values] if kind == "time" else list(values)

    def set_many(value: TagValue) -> None:
        seq = list(value)  # type: ignore[arg-type]
        if len(seq) != n:
            raise PlcError(f"tag '{tag.name}' ({tag.address}) holds {n} values; got {len(seq)}")
        pack_into(buf, off, *[to_wire(v) for v in seq])

    return get_many, set_many


@dataclass
class _Hook:
    start: int
    end: int
    tag: TagDef
    action: Callable[[TagDef], None]


@dataclass
class ProcessImage:
    """I, Q, M and DB areas as bytearrays, with typed tags by name.

    The program reads and writes ``image["unit1.slide_pos"]``; servers read and write the
    bytearrays in ``areas`` (and ``peripheral_inputs`` for I) under ``lock``.
    """

    tags: dict[str, TagDef]
    areas: dict[AreaKey, bytearray]
    peripheral_inputs: bytearray
    lock: threading.RLock = field(default_factory=threading.RLock)
    retained_areas: frozenset[AreaKey] = frozenset()

    def __post_init__(self) -> None:
        self._get: dict[str, Callable[[], TagValue]] = {}
        self._set: dict[str, Callable[[TagValue], None]] = {}
        self._ext_get: dict[str, Callable[[], TagValue]] = {}
        self._ext_set: dict[str, Callable[[TagValue], None]] = {}
        self._hooks: dict[AreaKey, list[_Hook]] = {}
        self._read_only: dict[AreaKey, list[TagDef]] = {}
        for tag in self.tags.values():
            if not tag.writable:
                self._read_only.setdefault(tag.key, []).append(tag)
        for tag in self.tags.values():
            self._get[tag.name], self._set[tag.name] = make_codec(tag, self.areas[tag.key])
            ext = self.external_buffer(tag.key)
            self._ext_get[tag.name], self._ext_set[tag.name] = make_codec(tag, ext)
        for tag in self.tags.values():
            if tag.initial is not None:
                self._set[tag.name](tag.initial)
                if tag.area == "I":
                    self._ext_set[tag.name](tag.initial)
        self._initial = {k: bytes(v) for k, v in self.areas.items()}
        self._initial_inputs = bytes(self.peripheral_inputs)
        self._retain_mask = self._build_retain_mask()

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        tags: Iterable[TagDef],
        sizes: dict[AreaKey, int] | None = None,
        retained_areas: Iterable[AreaKey] = (),
        source: str = "<tags>",
    ) -> ProcessImage:
        """Lay out the areas for ``tags`` (sizes at least cover every tag); all problems at once."""
        problems: list[str] = []
        by_name: dict[str, TagDef] = {}
        extent: dict[AreaKey, int] = {("I", 0): 0, ("Q", 0): 0, ("M", 0): 0}
        for tag in tags:
            if tag.name in by_name:
                problems.append(f"tags: '{tag.name}' is declared twice")
            by_name[tag.name] = tag
            extent[tag.key] = max(extent.get(tag.key, 0), tag.offset + tag.size)
        for key, size in (sizes or {}).items():
            if size < extent.get(key, 0):
                problems.append(
                    f"areas: {area_label(key)} has size {size} bytes but its tags need "
                    f"{extent[key]}; enlarge it or move the tags"
                )
            extent[key] = max(extent.get(key, 0), size)
        if problems:
            raise PlcConfigError(source, problems)
        # Areas are at least 2 bytes so that word-aligned probes at offset 0 are valid.
        areas = {key: bytearray(max(size, 2)) for key, size in extent.items()}
        periph = bytearray(len(areas[("I", 0)]))
        return cls(
            tags=by_name, areas=areas, peripheral_inputs=periph, retained_areas=frozenset(retained_areas)
        )

    def _build_retain_mask(self) -> dict[AreaKey, bytearray]:
        masks = {
            k: bytearray(b"\xff" * len(v) if k in self.retained_areas else len(v))
            for k, v in self.areas.items()
        }
        for tag in self.tags.values():
            if tag.retain:
                masks[tag.key][tag.offset : tag.offset + tag.size] = b"\xff" * tag.size
        return masks

    # -- the program's fast path ---------------------------------------------------------------
    def __getitem__(self, name: str) -> TagValue:
        return self._get[name]()

    def __setitem__(self, name: str, value: TagValue) -> None:
        self._set[name](value)

    def getter(self, name: str) -> Callable[[], TagValue]:
        """A bound getter for ``name`` (programs fetch these once, at start)."""
        return self._get[self._known(name)]

    def setter(self, name: str) -> Callable[[TagValue], None]:
        """A bound setter for ``name``."""
        return self._set[self._known(name)]

    def _known(self, name: str) -> str:
        if name not in self.tags:
            near = ", ".join(difflib.get_close_matches(name, list(self.tags), n=4, cutoff=0.6))
            raise PlcError(f"no tag '{name}' in the tag table" + (f" (similar: {near})" if near else ""))
        return name

    # -- clients (servers) -----------------------------------------------------------------------
    def external_buffer(self, key: AreaKey) -> bytearray:
        """The bytearray clients see for an area (I: the peripheral inputs)."""
        return self.peripheral_inputs if key == ("I", 0) else self.areas[key]

    def read_external(self, name: str) -> TagValue:
        """Read a tag as a client sees it."""
        with self.lock:
            return self._ext_get[self._known(name)]()

    def write_external(self, name: str, value: TagValue) -> None:
        """Write a tag as a client; refuses read-only tags; runs the tag's trigger afterwards."""
        tag = self.tags[self._known(name)]
        if not tag.writable:
            raise PlcError(f"tag '{name}' ({tag.address}) is read-only (access: read in the tag table)")
        with self.lock:
            self._ext_set[name](value)
        self.external_write_done(tag.key, tag.offset, tag.size)

    def read_only_overlap(
        self, key: AreaKey, start: int, nbytes: int, bit: int | None = None
    ) -> TagDef | None:
        """The first read-only tag a client write of ``nbytes`` at ``start`` (or one bit) would touch."""
        end = start + nbytes
        for tag in self._read_only.get(key, ()):
            if tag.offset >= end or tag.offset + tag.size <= start:
                continue
            if bit is not None and tag.datatype == "BOOL" and tag.bit != bit:
                continue
            return tag
        return None

    def add_write_hook(self, name: str, action: Callable[[TagDef], None]) -> None:
        """Run ``action(tag)`` after a client write covering tag ``name`` (outside the lock)."""
        tag = self.tags[self._known(name)]
        self._hooks.setdefault(tag.key, []).append(_Hook(tag.offset, tag.offset + tag.size, tag, action))

    def external_write_done(self, key: AreaKey, start: int, nbytes: int) -> None:
        """Tell the image a client wrote ``nbytes`` at ``start``; fires the hooks it covers."""
        for hook in self._hooks.get(key, ()):
            if hook.start < start + nbytes and start < hook.end:
                hook.action(hook.tag)

    # -- scan cycle and restarts ---------------------------------------------------------------
    def latch_inputs(self) -> None:
        """Copy the peripheral inputs into the I image (start of a scan; caller holds ``lock``)."""
        self.areas[("I", 0)][:] = self.peripheral_inputs

    def reset_non_retentive(self) -> None:
        """Warm restart: every byte not retentive returns to its initial value."""
        with self.lock:
            for key, buf in self.areas.items():
                mask, init = self._retain_mask[key], self._initial[key]
                if not any(mask):
                    buf[:] = init
                    continue
                for i, m in enumerate(mask):
                    if not m:
                        buf[i] = init[i]
            self.peripheral_inputs[:] = self._initial_inputs

    def reset_all(self) -> None:
        """Cold restart: every byte, retentive or not, returns to its initial value."""
        with self.lock:
            for key, buf in self.areas.items():
                buf[:] = self._initial[key]
            self.peripheral_inputs[:] = self._initial_inputs

    def retentive_snapshot(self) -> dict[str, str]:
        """Retentive bytes per area as hex (what a retain file stores)."""
        with self.lock:
            out = {}
            for key, mask in self._retain_mask.items():
                if any(mask):
                    buf = self.areas[key]
                    out[area_label(key)] = bytes(b if m else 0 for b, m in zip(buf, mask, strict=True)).hex()
            return out

    def restore_retentive(self, snapshot: dict[str, str]) -> list[str]:
        """Load retentive bytes saved by ``retentive_snapshot``; returns problems (size changes)."""
        problems = []
        labels = {area_label(k): k for k in self.areas}
        with self.lock:
            for label, hexdata in snapshot.items():
                key = labels.get(label)
                data = bytes.fromhex(hexdata)
                if key is None or len(data) != len(self.areas[key]):
                    problems.append(f"retained {label} does not match the tag table any more; ignored")
                    continue
                mask, buf = self._retain_mask[key], self.areas[key]
                for i, m in enumerate(mask):
                    if m:
                        buf[i] = data[i]
        return problems
