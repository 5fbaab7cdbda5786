"""A PLC's YAML file: program, cycle, clock, parameters and tag table (validated, all problems at once).

```yaml
name: psm
program: plc_emulator.programs.psm:PsmProgram   # module:class, a plc_emulator.programs.Program
cycle_time_s: 0.001        # OB1 period (s)
watchdog_s: 0.1            # a scan longer than this puts the CPU in STOP (s)
clock: virtual             # virtual (lock-step, a master advances k cycles) | realtime (wall clock)
system_db: 1               # the runtime's control and status block (sys.* tags)
retain_file: null          # where retentive memory is kept across processes (relative to this file)
parameters: {n_units: 2}   # handed to the program
areas: [{area: DB20, size: 64, retain: true}]
tags:
  - {name: unit1.slide_sp, address: DB10.DBD0:REAL, access: readwrite, unit: m, initial: 0.5}
```
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from plc_emulator.errors import PlcConfigError, PlcError
from plc_emulator.image import AreaKey, TagDef, parse_address

Clock = Literal["virtual", "realtime"]
_TAG_KEYS = {"name", "address", "access", "unit", "description", "retain", "initial", "trigger"}
_TOP_KEYS = {
    "name",
    "description",
    "program",
    "cycle_time_s",
    "watchdog_s",
    "clock",
    "system_db",
    "retain_file",
    "parameters",
    "areas",
    "tags",
}

# The runtime's own block: lock-step control and CPU status (offsets within system_db).
SYSTEM_TAGS: tuple[tuple[str, str, str, str | None, str], ...] = (
    ("sys.advance", "DBD0:DINT", "readwrite", None, "write k > 0: run k scan cycles now (virtual clock)"),
    (
        "sys.command",
        "DBW4:INT",
        "readwrite",
        None,
        "1 RUN, 2 STOP, 3 warm restart, 4 clear diagnostics, 5 save snapshot, 6 restore snapshot",
    ),
    ("sys.cpu_state", "DBB6:BYTE", "read", None, "0 STOP, 1 RUN"),
    ("sys.virtual_clock", "DBX7.0:BOOL", "read", None, "1 when the PLC runs in virtual-time lock-step"),
    ("sys.cycle_count", "DBD8:DINT", "read", None, "scan cycles since the last start"),
    ("sys.time_s", "DBD12:LREAL", "read", "s", "PLC time: cycles x cycle time (virtual) or wall time"),
    ("sys.cycle_time", "DBD20:TIME", "read", "s", "configured OB1 period"),
    ("sys.overruns", "DBD24:DINT", "read", None, "scans that took longer than the cycle time"),
    ("sys.last_cycle_us", "DBD28:REAL", "read", "us", "execution time of the last scan"),
    ("sys.max_cycle_us", "DBD32:REAL", "read", "us", "longest scan since start"),
    ("sys.diag_code", "DBW36:INT", "read", None, "0 none, 1 watchdog, 2 program error, 3 stop request"),
    (
        "sys.snapshot_slot",
        "DBW38:INT",
        "readwrite",
        None,
        "slot that commands 5 and 6 save to / restore from",
    ),
)
SYSTEM_TRIGGERS = {"sys.advance": "advance", "sys.command": "command"}


@dataclass
class PlcConfig:
    """Everything a soft-PLC needs to start, from its YAML file."""

    name: str
    program: str
    """``module:Class`` of the OB1 program."""
    tags: list[TagDef]
    cycle_time_s: float = 0.001
    watchdog_s: float = 0.1
    clock: Clock = "virtual"
    system_db: int = 1
    retain_file: Path | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    area_sizes: dict[AreaKey, int] = field(default_factory=dict)
    retained_areas: list[AreaKey] = field(default_factory=list)
    source: str = "<config>"

    def program_class(self) -> type:
        """Import the program class named by ``program``."""
        module_name, _, cls_name = self.program.partition(":")
        try:
            return getattr(importlib.import_module(module_name), cls_name)
        except (ImportError, AttributeError) as exc:
            raise PlcError(
                f"{self.source}: program: cannot import '{self.program}' ({exc}); "
                f"write it as 'package.module:ClassName'"
            ) from exc


def system_tags(db: int) -> list[TagDef]:
    """The runtime's control and status tags in ``DB<db>``."""
    return [
        TagDef.from_address(
            name,
            f"DB{db}.{addr}",
            access=acc,
            unit=unit,
            description=desc,  # type: ignore[arg-type]
            trigger=SYSTEM_TRIGGERS.get(name),
        )
        for name, addr, acc, unit, desc in SYSTEM_TAGS
    ]


def _parse_tag(i: int, raw: Any, problems: list[str]) -> TagDef | None:
    where = f"tags[{i}]"
    if not isinstance(raw, dict):
        problems.append(f"{where}: expected a mapping with name and address, got {raw!r}")
        return None
    unknown = set(raw) - _TAG_KEYS
    if unknown:
        problems.append(f"{where}: unknown field(s) {sorted(unknown)} (allowed: {sorted(_TAG_KEYS)})")
    name, address = raw.get("name"), raw.get("address")
    if not isinstance(name, str) or not isinstance(address, str):
        problems.append(f"{where}: 'name' and 'address' are required strings")
        return None
    access = raw.get("access", "readwrite")
    if access not in ("read", "readwrite"):
        problems.append(f"{where} ('{name}').access: '{access}' is not one of read, readwrite")
        return None
    try:
        return TagDef.from_address(
            name,
            address,
            access=access,
            unit=raw.get("unit"),
            description=str(raw.get("description", "")),
            retain=bool(raw.get("retain", False)),
            initial=raw.get("initial"),
            trigger=raw.get("trigger"),
        )
    except PlcError as exc:
        problems.append(f"{where} ('{name}').address: {exc}")
        return None


def _parse_areas(raw: Any, problems: list[str]) -> tuple[dict[AreaKey, int], list[AreaKey]]:
    sizes: dict[AreaKey, int] = {}
    retained: list[AreaKey] = []
    for i, item in enumerate(raw or []):
        label = str(item.get("area", "")) if isinstance(item, dict) else ""
        try:
            area, db, *_ = parse_address(
                f"{label}.DBB0:BYTE" if label.startswith("DB") else f"{label}B0:BYTE"
            )
        except PlcError:
            problems.append(f"areas[{i}].area: '{label}' is not I, Q, M or DBn")
            continue
        if "size" in item:
            sizes[(area, db)] = int(item["size"])
        if item.get("retain"):
            retained.append((area, db))
    return sizes, retained


def parse_config(data: Any, source: str = "<config>", base_dir: Path | None = None) -> PlcConfig:
    """Validate a loaded YAML mapping; raises ``PlcConfigError`` listing every problem."""
    if not isinstance(data, dict):
        raise PlcConfigError(source, ["the file must be a mapping with name, program and tags"])
    problems = [f"{k}: unknown field (allowed: {sorted(_TOP_KEYS)})" for k in sorted(set(data) - _TOP_KEYS)]
    for key in ("name", "program"):
        if not isinstance(data.get(key), str):
            problems.append(f"{key}: required (a string)")
    cycle = float(data.get("cycle_time_s", 0.001))
    watchdog = float(data.get("watchdog_s", max(0.1, 10 * cycle)))
    if not cycle > 0:
        problems.append(f"cycle_time_s: must be > 0 s, got {cycle}")
    if not watchdog >= cycle:
        problems.append(f"watchdog_s: must be at least cycle_time_s ({cycle} s), got {watchdog}")
    clock = data.get("clock", "virtual")
    if clock not in ("virtual", "realtime"):
        problems.append(f"clock: '{clock}' is not one of virtual, realtime")
    system_db = int(data.get("system_db", 1))
    tags = [t for i, raw in enumerate(data.get("tags") or []) if (t := _parse_tag(i, raw, problems))]
    if any(t.key == ("DB", system_db) for t in tags):
        problems.append(
            f"tags: DB{system_db} is the runtime's system block (system_db); move these tags "
            f"or set system_db to a free number"
        )
    sizes, retained = _parse_areas(data.get("areas"), problems)
    if problems:
        raise PlcConfigError(source, problems)
    retain = data.get("retain_file")
    retain_path = None if retain is None else (base_dir or Path.cwd()) / str(retain)
    return PlcConfig(
        name=data["name"],
        program=data["program"],
        tags=system_tags(system_db) + tags,
        cycle_time_s=cycle,
        watchdog_s=watchdog,
        clock=clock,
        system_db=system_db,
        retain_file=retain_path,
        parameters=dict(data.get("parameters") or {}),
        area_sizes=sizes,
        retained_areas=retained,
        source=source,
    )


def load_config(path: str | Path) -> PlcConfig:
    """Read and validate a PLC YAML file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError as exc:
        raise PlcError(
            f"{path}: no such PLC file; give the path of a YAML such as plc_emulator/programs/psm.yaml"
        ) from exc
    except yaml.YAMLError as exc:
        raise PlcConfigError(str(path), [f"not valid YAML: {exc}"]) from exc
    return parse_config(data, source=str(path), base_dir=path.parent)
