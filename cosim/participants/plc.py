"""A PLC as a participant: a client over S7 (python-snap7) or OPC UA (asyncua), never its memory.

Scenario entry (``source`` is the PLC's YAML, read for its tag table: addresses, types,
units, cycle time; paths are relative to the scenario)::

    - name: plc
      kind: plc
      source: ../plc_emulator/programs/psm.yaml
      options:
        protocol: s7                 # s7 | opcua
        address: 127.0.0.1:1102      # s7: HOST[:PORT]; opcua: opc.tcp://HOST:PORT
        rack: 0                      # s7 only
        slot: 1
        clock: virtual               # virtual: advance the PLC by dt / cycle_time scans per step;
                                     # realtime: the PLC runs on its own, the step paces to the wall clock
        restart: none                # none | warm | cold: restart a soft-PLC at setup (reproducible runs)
        emulator: false              # true: start the soft-PLC of `source` in this process (port 0)
        inputs:  {slide_sp: unit1.slide_sp}     # scenario variable -> tag written before each step
        outputs: {slide_cmd: unit1.slide_cmd}   # scenario variable <- tag read after each step

Pointing it at a real S7-1500 is a change of ``address`` (and ``clock: realtime``: a real CPU
has no virtual time); the tag table must then describe the CPU's non-optimised DBs.

Per communication step over S7: one write per contiguous run of input tags, one write of k to
``sys.advance`` (virtual clock; acknowledged after the k scans), one read per cluster of
output tags. Over OPC UA: one write request, one ``Advance`` call, one read request. Every
foreign call goes through ``_call``, which turns a library error into a ``ParticipantError``
naming the participant, the call, the tags and what to do.
"""

from __future__ import annotations

import difflib
import pickle
import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from cosim.errors import ParticipantError
from cosim.participant import Participant, Value, Variable
from cosim.participants.plc_links import OpcUaLink, Range, S7Link, plan
from plc_emulator.config import PlcConfig, load_config
from plc_emulator.errors import PlcError
from plc_emulator.image import TagDef

_VARTYPE = {"bool": "Boolean", "int": "Integer", "float": "Real", "time": "Real"}
_CYCLES = "__plc_cycle_count__"  # the hidden variable read with the outputs in virtual time
_RESTARTS = {"none": 0, "warm": 3, "cold": 7}  # sys.command values
_OPTIONS = {
    "restart",
    "protocol",
    "address",
    "rack",
    "slot",
    "clock",
    "emulator",
    "inputs",
    "outputs",
    "user",
    "password",
    "timeout_s",
}


class PlcParticipant(Participant):
    """Scenario variables mapped to PLC tags, over S7 or OPC UA, in virtual or real time."""

    def __init__(self, name: str, config: PlcConfig, options: Mapping[str, Any]):
        unknown = sorted(set(options) - _OPTIONS)
        if unknown:
            raise ValueError(f"participant '{name}': unknown option(s) {unknown} (known: {sorted(_OPTIONS)})")
        self.name = name
        self.config = config
        self.protocol = str(options.get("protocol", "s7"))
        self.clock = str(options.get("clock", config.clock))
        self.emulate = bool(options.get("emulator", False))
        self.address = str(
            options.get("address", "127.0.0.1:1102" if self.protocol == "s7" else "opc.tcp://127.0.0.1:4840")
        )
        self.options = dict(options)
        self.restart = str(options.get("restart", "none"))
        if self.restart not in _RESTARTS:
            raise ValueError(
                f"participant '{name}': options.restart is none, warm or cold (got {self.restart!r})"
            )
        if self.protocol not in ("s7", "opcua") or self.clock not in ("virtual", "realtime"):
            raise ValueError(
                f"participant '{name}': options.protocol is s7 or opcua and options.clock is virtual "
                f"or realtime (got {self.protocol!r}, {self.clock!r})"
            )
        self.inputs = self._map(options.get("inputs") or {}, "inputs", need_write=True)
        self.outputs = self._map(options.get("outputs") or {}, "outputs", need_write=False)
        self._in_values: dict[str, Value] = {}
        self._out_values: dict[str, Value] = {var: 0 for var in self.outputs}
        self._link: Any = None
        self._emulator: Any = None
        self._t0_wall = 0.0
        self._start_time = 0.0
        self.cycles = 0
        self._slot = 0

    @classmethod
    def from_spec(cls, spec: Any, base_dir: Path) -> PlcParticipant:
        """Build from a ``cosim.scenario.ParticipantSpec`` (``source``: the PLC's YAML)."""
        try:
            config = load_config(Path(base_dir) / spec.source)
        except PlcError as exc:
            raise ValueError(str(exc)) from exc
        participant = cls(spec.name, config, spec.options)
        participant._in_values.update({k: v for k, v in spec.start_values.items() if k in participant.inputs})
        return participant

    def _map(self, mapping: Mapping[str, str], field: str, need_write: bool) -> dict[str, TagDef]:
        tags = {t.name: t for t in self.config.tags}
        out, problems = {}, []
        for var, tag_name in mapping.items():
            tag = tags.get(tag_name) or _element(tags, str(tag_name), problems, f"options.{field}.{var}")
            if tag is None and problems and problems[-1].startswith(f"options.{field}.{var}:"):
                continue
            if tag is None:
                near = ", ".join(difflib.get_close_matches(str(tag_name), list(tags), n=4, cutoff=0.6))
                problems.append(
                    f"options.{field}.{var}: no tag '{tag_name}' in {self.config.source}"
                    + (f" (similar: {near})" if near else "")
                )
            elif tag.count != 1:
                problems.append(
                    f"options.{field}.{var}: tag '{tag_name}' is an array of {tag.count}; map one element "
                    f"of it, e.g. {tag_name}[0]"
                )
            elif need_write and not tag.writable:
                problems.append(f"options.{field}.{var}: tag '{tag_name}' ({tag.address}) is read-only")
            else:
                out[var] = tag
        if problems:
            raise ValueError(f"participant '{self.name}': " + "; ".join(problems))
        return out

    # -- the contract --------------------------------------------------------------------------
    def variables(self) -> list[Variable]:
        def var(name: str, tag: TagDef, causality: str) -> Variable:
            return Variable(name, causality, _VARTYPE[tag.kind], tag.unit, description=tag.description)  # type: ignore[arg-type]

        return [var(n, t, "input") for n, t in self.inputs.items()] + [
            var(n, t, "output") for n, t in self.outputs.items()
        ]

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        self._start_time = start_time
        if self.emulate:
            self._start_emulator()
        self._link = self._call("connect", self._connect)
        if self.restart != "none":  # a soft-PLC starts over (cold: retentive memory too)
            self._call(f"{self.restart} restart", self._link.command, _RESTARTS[self.restart], t=start_time)
        state = self._call("read CPU state", self._link.cpu_state)
        if state != "RUN":
            raise ParticipantError(
                self.name,
                "setup",
                f"the PLC at {self.address} is in {state}; start it "
                "(RUN switch, plc_hot_start, or sys.command = 1) before the run",
                start_time,
            )
        if self.clock == "virtual":
            self._check_virtual_clock(start_time)
        self._build_plans()
        self._in_values.update({k: v for k, v in parameters.items() if k in self.inputs})
        self._write_inputs(start_time)
        if self.clock == "virtual" and self.protocol == "opcua":
            self.cycles = self._call("advance", self._advance, 0, t=start_time)
        self._read_outputs(start_time)
        self._t0_wall = time.perf_counter()

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        self._in_values.update(values)

    def step(self, t: float, dt: float) -> None:
        k = max(1, round(dt / self.config.cycle_time_s)) if self.clock == "virtual" else None
        before = self.cycles
        if self.protocol == "s7":  # one write request (inputs + advance), one read request
            self._write_inputs(t, advance_k=k)
        else:
            self._write_inputs(t)
            if k is not None:
                self.cycles = self._call("advance", self._advance, k, t=t)
        if k is None:
            delay = self._t0_wall + (t + dt - self._start_time) - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        self._read_outputs(t + dt)
        if k is not None and self.cycles - before != k:
            raise ParticipantError(
                self.name,
                "advance",
                f"the PLC ran {self.cycles - before} of {k} scans; it went to STOP (watchdog or "
                "program error: read its diagnostics, sys.diag_code) or another client drives it too",
                t,
            )

    def get_outputs(self) -> dict[str, Value]:
        return dict(self._out_values)

    @property
    def can_save_state(self) -> bool:
        """In virtual time: the PLC keeps snapshots (sys.command 5/6); a wall clock cannot go back."""
        return self.clock == "virtual"

    def save_state(self) -> bytes:
        """Have the PLC snapshot itself into a slot; the bytes name the slot and hold our own state."""
        if not self.can_save_state:
            raise NotImplementedError(
                f"participant '{self.name}': a PLC on the wall clock cannot save its state"
            )
        self._slot = self._slot % 32767 + 1
        cycles = self._call("save_state", self._link.snapshot, "save", self._slot)
        plans = [(bytes(r.buf), r.written) for r in getattr(self, "_write_plan", [])]
        return pickle.dumps(
            {
                "slot": self._slot,
                "cycles": cycles,
                "in": dict(self._in_values),
                "out": dict(self._out_values),
                "plans": plans,
            }
        )

    def load_state(self, state: bytes) -> None:
        """Return the PLC to the snapshot ``save_state`` made (it must still hold that slot)."""
        saved = pickle.loads(state)  # noqa: S301 -- bytes made by save_state above
        cycles = self._call("load_state", self._link.snapshot, "restore", saved["slot"])
        if cycles != saved["cycles"]:
            raise ParticipantError(
                self.name,
                "load_state",
                f"the PLC did not return to snapshot slot "
                f"{saved['slot']} (cycle {cycles}, expected {saved['cycles']}); it keeps "
                "the newest 256 snapshots: restore a more recent one",
            )
        self.cycles = cycles
        self._in_values, self._out_values = dict(saved["in"]), dict(saved["out"])
        for r, (buf, written) in zip(getattr(self, "_write_plan", []), saved["plans"], strict=True):
            r.buf[:], r.written = buf, written

    def terminate(self) -> None:
        if self._link is not None:
            try:
                self._link.close()
            finally:
                self._link = None
        if self._emulator is not None:
            self._emulator.close()
            self._emulator = None

    # -- plumbing ------------------------------------------------------------------------------
    def _start_emulator(self) -> None:
        from plc_emulator.host import ServeOptions, SoftPlc

        opts = ServeOptions(
            s7="127.0.0.1:0" if self.protocol == "s7" else None,
            opcua="opc.tcp://127.0.0.1:0" if self.protocol == "opcua" else None,
            clock=self.clock,
        )  # type: ignore[arg-type]
        self._emulator = SoftPlc(self.config.source, opts).start()
        if self.protocol == "s7":
            host, port = self._emulator.s7_address
            self.address = f"{host}:{port}"
        else:
            self.address = self._emulator.opcua_endpoint

    def _connect(self) -> Any:
        if self.protocol == "s7":
            host, _, port = self.address.partition(":")
            return S7Link(
                host,
                int(port or 102),
                int(self.options.get("rack", 0)),
                int(self.options.get("slot", 1)),
                self.config.system_db,
            )
        return OpcUaLink(
            self.address,
            f"urn:dem-cosim:plc:{self.config.name}",
            self.options.get("user"),
            self.options.get("password"),
            float(self.options.get("timeout_s", 4.0)),
        )

    def _check_virtual_clock(self, t: float) -> None:
        try:
            virtual = self._link.has_virtual_clock()
        except Exception as exc:  # no system block: a real CPU, or a PLC without virtual time
            raise ParticipantError(
                self.name,
                "setup",
                f"the PLC at {self.address} has no virtual-time "
                f"block (DB{self.config.system_db}: {exc}); a real CPU runs on its own "
                "clock: set options.clock: realtime",
                t,
            ) from exc
        if not virtual:
            raise ParticipantError(
                self.name,
                "setup",
                f"the PLC at {self.address} runs on the wall clock "
                "(clock: realtime); set options.clock: realtime, or serve it with "
                "--clock virtual for lock-step",
                t,
            )

    def _build_plans(self) -> None:
        if self.protocol == "s7":
            self._write_plan = plan(list(self.inputs.items()), for_write=True)
            self._read_plan = plan(list(self.outputs.items()), for_write=False)
            if self._write_plan:  # start from the PLC's bytes: an input without a value keeps its own
                self._call("read", self._link.read, self._write_plan, tags=list(self.inputs))
            cycles = TagDef.from_address("sys.cycle_count", f"DB{self.config.system_db}.DBD8:DINT")
            self._cycle_range = plan([(_CYCLES, cycles)], for_write=False)[0]
        else:
            from plc_emulator.servers.opcua import VARIANT_TYPES

            self._vt = {v: VARIANT_TYPES[t.datatype] for v, t in {**self.inputs, **self.outputs}.items()}
            elements = [v for v, t in self.inputs.items() if "[" in t.name]
            if elements:
                raise ParticipantError(
                    self.name,
                    "setup",
                    f"inputs {elements} are array elements; over OPC UA "
                    "only whole tags are written: use protocol: s7 or map a scalar tag",
                )
            self._in_nodes = {v: self._link.node(t.name) for v, t in self.inputs.items()}
            split = {v: t.name.partition("[") for v, t in self.outputs.items()}
            self._out_nodes = {v: self._link.node(name) for v, (name, _, _) in split.items()}
            self._out_index = {v: int(rest[:-1]) if rest else None for v, (_, _, rest) in split.items()}

    def _advance(self, k: int) -> int:
        return self._link.advance(k)

    def _write_inputs(self, t: float, advance_k: int | None = None) -> None:
        if self.protocol == "s7":
            changed = []
            for r in self._write_plan:
                before = bytes(r.buf)
                for var, tag in r.tags:
                    if var in self._in_values:
                        self._encode(r, var, tag, t)
                has_value = any(var in self._in_values for var, _ in r.tags)
                if r.buf != before or (has_value and not r.written):  # unchanged inputs are not sent again
                    changed.append(r)
            names = [tag.name for r in changed for _, tag in r.tags] + (["sys.advance"] if advance_k else [])
            self._call("write", self._link.exchange_write, changed, advance_k, t=t, tags=names)
            for r in changed:
                r.written = True
        elif self._in_values:
            names = [v for v in self._in_values if v in self._in_nodes]
            variants = [self._link.ua.Variant(self._in_values[v], self._vt[v]) for v in names]
            self._call(
                "write",
                self._link.write_values,
                [self._in_nodes[v] for v in names],
                variants,
                t=t,
                tags=[self.inputs[v].name for v in names],
            )

    def _encode(self, r: Range, var: str, tag: TagDef, t: float) -> None:
        value = self._in_values[var]
        try:
            r.codecs[var][1](value)
        except (struct.error, TypeError, ValueError) as exc:
            raise ParticipantError(
                self.name,
                f"set_inputs {var}",
                f"{value!r} does not fit tag '{tag.name}' ({tag.address}, {tag.datatype}): {exc}",
                t,
            ) from exc

    def _read_outputs(self, t: float) -> None:
        if self.protocol == "s7":
            ranges = self._read_plan + ([self._cycle_range] if self.clock == "virtual" else [])
            if ranges:
                self._call("read", self._link.read, ranges, t=t, tags=list(self.outputs))
            for r in self._read_plan:
                for var, _tag in r.tags:
                    self._out_values[var] = r.codecs[var][0]()
            if self.clock == "virtual":
                self.cycles = int(self._cycle_range.codecs[_CYCLES][0]())
        elif self._out_nodes:
            names = list(self._out_nodes)
            values = self._call(
                "read",
                self._link.read_values,
                [self._out_nodes[v] for v in names],
                t=t,
                tags=[self.outputs[v].name for v in names],
            )
            for v, value in zip(names, values, strict=True):
                index = self._out_index[v]
                self._out_values[v] = value if index is None else value[index]

    def _call(
        self,
        call: str,
        fn: Callable[..., Any],
        *args: Any,
        t: float | None = None,
        tags: list[str] | None = None,
    ) -> Any:
        """The one place a client-library error becomes a ParticipantError (STYLE.md rule 4)."""
        try:
            return fn(*args)
        except ParticipantError:
            raise
        except Exception as exc:  # snap7, asyncua and socket errors have no common base
            what = f" of tag(s) {', '.join(tags)}" if tags else ""
            hint = _hint(str(exc), self.protocol, self.address)
            raise ParticipantError(
                self.name, f"{call}{what}", f"{type(exc).__name__}: {exc}{hint}", t
            ) from exc


def _element(tags: dict[str, TagDef], text: str, problems: list[str], where: str) -> TagDef | None:
    """``name[i]``: element i of an array tag, as a scalar tag of its own (None if not that form)."""
    name, sep, rest = text.partition("[")
    if not sep or not rest.endswith("]") or name not in tags:
        return None
    array = tags[name]
    try:
        index = int(rest[:-1])
    except ValueError:
        problems.append(f"{where}: '{text}': the index must be an integer")
        return None
    if not 0 <= index < array.count or array.datatype == "BOOL":
        problems.append(f"{where}: '{text}': {name} ({array.address}) has elements 0..{array.count - 1}")
        return None
    element_size = array.size // array.count
    return replace(
        array,
        name=text,
        offset=array.offset + index * element_size,
        count=1,
        address=f"{array.address} [{index}]",
    )


def _hint(message: str, protocol: str, address: str) -> str:
    """What to do next, from the words of a client-library error."""
    low = message.lower()
    if "not allowed" in low or "accessdenied" in low or "0x03" in low:
        return "; the tag is read-only in the PLC (access: read in its tag table)"
    if "does not exist" in low or "0x0a" in low or "invalid address" in low or "0x05" in low:
        return "; the address is outside the PLC's areas: check the tag table against the PLC's DBs"
    if "refused" in low or "timed out" in low or "connect" in low:
        return f"; is a PLC listening on {address} ({protocol})? start one with `cosim plc serve`"
    return ""
