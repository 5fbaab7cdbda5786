"""Helpers of the soft-PLC tests: the shipped YAMLs, a tiny counter program."""

from __future__ import annotations

from pathlib import Path

from plc_emulator.config import parse_config
from plc_emulator.programs import Program
from plc_emulator.runtime import PlcRuntime

PROGRAMS = Path(__file__).resolve().parents[2] / "plc_emulator" / "programs"
PSM_YAML = PROGRAMS / "psm.yaml"
GRID_YAML = PROGRAMS / "grid_task.yaml"


class Counter(Program):
    """A tiny OB1: counts scans, doubles an input, can be told to sleep or fail."""

    required_tags = ("count", "inp", "out", "sleep_ms", "fail")

    def cycle(self, t_s: float, dt_s: float) -> None:
        img = self.image
        img["count"] = img["count"] + 1
        img["out"] = 2.0 * img["inp"]
        if img["fail"]:
            raise ZeroDivisionError("the test asked OB1 to fail")
        if img["sleep_ms"]:
            import time

            time.sleep(img["sleep_ms"] * 1e-3)


COUNTER_TAGS = [
    {"name": "count", "address": "DB10.DBD0:DINT", "access": "read"},
    {"name": "sleep_ms", "address": "DB10.DBD4:REAL"},
    {"name": "fail", "address": "DB10.DBX8.0:BOOL"},
    {"name": "keep", "address": "DB10.DBD10:REAL", "retain": True, "initial": 1.25},
    {"name": "scratch", "address": "MW0:INT", "initial": 7},
    {"name": "inp", "address": "%ID0:REAL"},
    {"name": "out", "address": "QD0:REAL", "access": "read", "unit": "m"},
]


def counter_runtime(**overrides: object) -> PlcRuntime:
    """A runtime of the Counter program (virtual clock, 1 ms cycle, 50 ms watchdog by default)."""
    data = {
        "name": "counter",
        "program": "x:y",
        "cycle_time_s": 0.001,
        "watchdog_s": 0.05,
        "tags": COUNTER_TAGS,
        **overrides,
    }
    return PlcRuntime(parse_config(data, source="counter.yaml"), program_factory=Counter)
