"""A tag-level S7 client for the HIL scripts: names from psm.yaml, bytes over the wire."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import snap7
from snap7.type import Area, WordLen

from plc_emulator.config import load_config
from plc_emulator.image import TagDef, make_codec

PSM_YAML = Path(__file__).resolve().parents[2] / "plc_emulator" / "programs" / "psm.yaml"
_AREAS = {"I": Area.PE, "Q": Area.PA, "M": Area.MK, "DB": Area.DB}


class TagClient:
    """Read and write PSM tags by name over S7 (the controller may be real or emulated)."""

    def __init__(self, host: str, port: int, rack: int = 0, slot: int = 1):
        self.tags: dict[str, TagDef] = {t.name: t for t in load_config(PSM_YAML).tags}
        self.client = snap7.Client()
        self.client.connect(host, rack, slot, port)

    def read(self, name: str) -> float | int | bool | list:
        tag = self.tags[name]
        buf = self.client.read_area(_AREAS[tag.area], tag.db, tag.offset, tag.size)
        return make_codec(tag.__class__(**{**tag.__dict__, "offset": 0}), buf)[0]()

    def write(self, name: str, value: float | int | bool | list) -> None:
        tag = self.tags[name]
        if tag.datatype == "BOOL":  # one bit, the rest of the byte is left alone
            start = tag.offset * 8 + tag.bit
            self.client.write_area(
                _AREAS[tag.area], tag.db, start, bytearray([int(bool(value))]), WordLen.Bit
            )
            return
        buf = bytearray(tag.size)
        make_codec(tag.__class__(**{**tag.__dict__, "offset": 0}), buf)[1](value)
        self.client.write_area(_AREAS[tag.area], tag.db, tag.offset, buf)

    def pulse(self, name: str) -> None:
        """A rising edge (reset buttons): write 1, let a few scans see it, write 0."""
        self.write(name, True)
        time.sleep(0.02)
        self.write(name, False)

    def wait_for(self, condition: Callable[[], bool], timeout_s: float, period_s: float = 0.002) -> float:
        """Poll until ``condition()``; returns the wall time it took (raises on timeout)."""
        t0 = time.perf_counter()
        while not condition():
            if time.perf_counter() - t0 > timeout_s:
                raise TimeoutError(f"condition not met within {timeout_s} s")
            time.sleep(period_s)
        return time.perf_counter() - t0

    def close(self) -> None:
        self.client.disconnect()
