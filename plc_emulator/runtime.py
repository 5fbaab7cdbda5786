"""The scan cycle: latch inputs -> OB1 -> outputs, on a virtual or a wall clock.

Two clocks (``clock`` in the PLC's YAML):

- **virtual** (lock-step, as PLCSIM Advanced's virtual time and single-step modes): nothing
  moves until a master calls ``advance(k)``; then exactly k scans run back to back, each
  ``cycle_time_s`` of PLC time later than the one before, and the call returns when they are
  done. Clients drive it by writing k to ``sys.advance`` (S7 or OPC UA; the write is
  acknowledged after the k scans, so a read that follows sees their result) or by calling
  the OPC UA method ``Advance``. Two runs fed the same inputs give identical traces.
- **realtime**: a thread runs a scan every ``cycle_time_s`` of wall time (hardware in the loop).

Cycle-time monitoring: a scan longer than ``cycle_time_s`` (virtual) or a missed period
(realtime) counts as an overrun (``sys.overruns``); a scan longer than ``watchdog_s`` puts the
CPU in STOP with a diagnostic, as does an exception in the program. RUN and STOP follow
``run()``/``stop()``, ``sys.command`` and the S7 PLC-control requests. A STOP -> RUN
transition is a warm restart: non-retentive memory returns to its initial values, retentive
tags and areas keep theirs; with ``retain_file`` they also survive the process.

Snapshots (as PLCSIM Advanced's): ``sys.command = 5`` saves the whole CPU (areas, counters,
virtual time, program state) under ``sys.snapshot_slot``, ``6`` returns to it, so a master can
branch or reset a co-simulation that includes the PLC.
"""

from __future__ import annotations

import enum
import json
import pickle
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable

from plc_emulator.config import PlcConfig
from plc_emulator.errors import PlcError
from plc_emulator.image import ProcessImage, TagDef
from plc_emulator.programs import Program

MAX_ADVANCE = 1_000_000  # cycles in one advance request (about 17 min of PLC time at 1 ms)
MAX_SNAPSHOTS = 256  # snapshots kept in memory per PLC


class CpuState(enum.IntEnum):
    """Operating state of the CPU (values as in ``sys.cpu_state``)."""

    STOP = 0
    RUN = 1


class DiagCode(enum.IntEnum):
    """Why the CPU last stopped (``sys.diag_code``)."""

    NONE = 0
    WATCHDOG = 1
    PROGRAM_ERROR = 2
    STOP_REQUEST = 3


class PlcRuntime:
    """A soft-PLC CPU: process image, program, clock, cycle monitoring, RUN/STOP."""

    def __init__(self, config: PlcConfig, program_factory: Callable[..., Program] | None = None):
        self.config = config
        self.cycle_time_s = config.cycle_time_s
        self.watchdog_s = config.watchdog_s
        self.clock = config.clock
        self.image = ProcessImage.build(config.tags, config.area_sizes, config.retained_areas, config.source)
        factory = program_factory or config.program_class()
        self.program: Program = factory(self.image, config.parameters, config.cycle_time_s)
        self.state = CpuState.STOP
        self.cycle_count = 0
        self.time_s = 0.0
        self.overruns = 0
        self.last_cycle_s = 0.0
        self.max_cycle_s = 0.0
        self.diag_code = DiagCode.NONE
        self.diagnostics: deque[str] = deque(maxlen=100)
        self.state_listeners: list[Callable[[CpuState], None]] = []
        self._scan_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._snapshots: OrderedDict[int, bytes] = OrderedDict()
        self._sys = {
            n.split(".", 1)[1]: self.image.setter(n) for n in self.image.tags if n.startswith("sys.")
        }
        self._restore_retain()
        self._publish_status()
        self._sys["cycle_time"](self.cycle_time_s)
        self._sys["virtual_clock"](self.clock == "virtual")
        for tag in self.image.tags.values():
            if tag.trigger == "advance":
                self.image.add_write_hook(tag.name, self._on_advance_written)
            elif tag.trigger == "command":
                self.image.add_write_hook(tag.name, self._on_command_written)
            elif tag.trigger is not None:
                raise PlcError(
                    f"{config.source}: tag '{tag.name}'.trigger: '{tag.trigger}' is not one of "
                    f"advance, command"
                )

    # -- RUN / STOP ------------------------------------------------------------------------------
    def run(self) -> None:
        """STOP -> RUN: warm restart (non-retentive memory reset), OB100, then scans may run."""
        with self._scan_lock:
            if self.state is CpuState.RUN:
                return
            self.image.reset_non_retentive()
            self.cycle_count, self.time_s = 0, 0.0
            self.overruns, self.max_cycle_s, self.last_cycle_s = 0, 0.0, 0.0
            self._sys["cycle_time"](self.cycle_time_s)
            self._sys["virtual_clock"](self.clock == "virtual")
            with self.image.lock:
                try:
                    self.program.startup()
                except Exception as exc:  # a faulty program must stop the CPU, not the server
                    self._to_stop(DiagCode.PROGRAM_ERROR, f"OB100 raised {exc!r}")
                    return
                self.state = CpuState.RUN
                self.diag_code = DiagCode.NONE
                self._publish_status()
        self._notify()

    def stop(self, reason: str = "stop requested") -> None:
        """RUN -> STOP. The Q image keeps its last values (a real CPU's output modules would go to
        their substitute values; the image is left as it was so clients can inspect it)."""
        with self._scan_lock, self.image.lock:
            if self.state is CpuState.STOP:
                return
            self._to_stop(DiagCode.STOP_REQUEST, reason)

    def _to_stop(self, code: DiagCode, text: str) -> None:
        self.state = CpuState.STOP
        self.diag_code = code
        self.diagnostics.append(f"cycle {self.cycle_count} t={self.time_s:.6f} s: STOP: {text}")
        self._publish_status()
        self._notify()

    def _notify(self) -> None:
        for listener in self.state_listeners:
            listener(self.state)

    # -- lock-step -------------------------------------------------------------------------------
    def advance(self, k: int) -> int:
        """Run ``k`` scans now (virtual clock); returns the cycle count afterwards."""
        if self.clock != "virtual":
            raise PlcError(
                "advance: this PLC runs on the wall clock (clock: realtime); "
                "lock-step needs clock: virtual in its YAML or --clock virtual"
            )
        if not 0 <= k <= MAX_ADVANCE:
            raise PlcError(f"advance: k={k} cycles is outside 0..{MAX_ADVANCE}")
        with self._scan_lock:
            if self.state is not CpuState.RUN and k:
                raise PlcError(
                    f"advance: the CPU is in STOP ({self.last_diagnostic()}); "
                    f"start it (sys.command = 1, plc_hot_start or run()) first"
                )
            dt = self.cycle_time_s
            for _ in range(k):
                exec_s = self._scan(dt)
                if exec_s > dt:
                    self.overruns += 1
                    self._sys["overruns"](self.overruns)
                if self.state is not CpuState.RUN:
                    break
            return self.cycle_count

    def _on_advance_written(self, tag: TagDef) -> None:
        with self.image.lock:
            k = int(self.image[tag.name])
            self.image[tag.name] = 0
        if k:
            try:
                self.advance(k)
            except PlcError as exc:
                self.diagnostics.append(f"cycle {self.cycle_count}: {tag.name} = {k} refused: {exc}")

    def _on_command_written(self, tag: TagDef) -> None:
        with self.image.lock:
            cmd = int(self.image[tag.name])
            self.image[tag.name] = 0
        if cmd == 1:
            self.run()
        elif cmd == 2:
            self.stop(f"{tag.name} = 2 written by a client")
        elif cmd == 3:
            self.stop(f"{tag.name} = 3 (warm restart) written by a client")
            self.run()
        elif cmd == 4:
            with self.image.lock:
                self.diag_code = DiagCode.NONE
                self.overruns, self.max_cycle_s = 0, 0.0
                self._publish_status()
        elif cmd == 7:
            self.stop(f"{tag.name} = 7 (cold restart) written by a client")
            self.image.reset_all()
            self.run()
        elif cmd in (5, 6):
            slot = int(self.image["sys.snapshot_slot"])
            try:
                self.save_snapshot(slot) if cmd == 5 else self.restore_snapshot(slot)
            except PlcError as exc:
                self.diagnostics.append(f"cycle {self.cycle_count}: {tag.name} = {cmd} refused: {exc}")

    # -- snapshots (PLCSIM Advanced's snapshots in virtual time) -----------------------------------
    def snapshot_bytes(self) -> bytes:
        """The whole CPU: every area, the peripheral inputs, counters, clock and program state."""
        with self._scan_lock, self.image.lock:
            return pickle.dumps(
                {
                    "areas": {k: bytes(v) for k, v in self.image.areas.items()},
                    "inputs": bytes(self.image.peripheral_inputs),
                    "counters": (self.cycle_count, self.time_s, self.overruns, self.max_cycle_s),
                    "state": int(self.state),
                    "diag": int(self.diag_code),
                    "program": self.program.get_state(),
                }
            )

    def load_snapshot_bytes(self, data: bytes) -> None:
        """Return to a ``snapshot_bytes`` of this PLC (same tag table)."""
        snap = pickle.loads(data)  # noqa: S301 -- our own snapshots, kept in this process
        with self._scan_lock, self.image.lock:
            if {k: len(v) for k, v in snap["areas"].items()} != {
                k: len(v) for k, v in self.image.areas.items()
            }:
                raise PlcError(
                    "snapshot: it was taken with another tag table; restore it on the PLC that made it"
                )
            for key, buf in self.image.areas.items():
                buf[:] = snap["areas"][key]
            self.image.peripheral_inputs[:] = snap["inputs"]
            self.cycle_count, self.time_s, self.overruns, self.max_cycle_s = snap["counters"]
            self.state, self.diag_code = CpuState(snap["state"]), DiagCode(snap["diag"])
            self.program.set_state(snap["program"])
            self._publish_status()
        self._notify()

    def save_snapshot(self, slot: int) -> None:
        """Keep a snapshot in memory under ``slot`` (the oldest of MAX_SNAPSHOTS is dropped)."""
        self._snapshots[slot] = self.snapshot_bytes()
        self._snapshots.move_to_end(slot)
        while len(self._snapshots) > MAX_SNAPSHOTS:
            self._snapshots.popitem(last=False)

    def restore_snapshot(self, slot: int) -> None:
        """Return to the snapshot saved under ``slot``."""
        data = self._snapshots.get(slot)
        if data is None:
            raise PlcError(
                f"snapshot slot {slot} is empty (saved: {sorted(self._snapshots)[:10]}); "
                f"save one with sys.command = 5 first"
            )
        self.load_snapshot_bytes(data)

    # -- the scan --------------------------------------------------------------------------------
    def _scan(self, dt_s: float) -> float:
        """One scan under the image lock; returns its execution time (s). Caller holds _scan_lock."""
        image = self.image
        with image.lock:
            image.latch_inputs()
            t0 = time.perf_counter()
            try:
                self.program.cycle(self.time_s + dt_s, dt_s)
            except Exception as exc:  # a PLC with a faulty OB1 goes to STOP with a diagnostic
                self._to_stop(DiagCode.PROGRAM_ERROR, f"OB1 raised {exc!r}")
                return time.perf_counter() - t0
            exec_s = time.perf_counter() - t0
            self.cycle_count += 1
            self.time_s = (
                self.cycle_count * self.cycle_time_s if self.clock == "virtual" else self.time_s + dt_s
            )
            self.last_cycle_s = exec_s
            self.max_cycle_s = max(self.max_cycle_s, exec_s)
            if exec_s > self.watchdog_s:
                self._to_stop(
                    DiagCode.WATCHDOG,
                    f"scan took {exec_s * 1e3:.3f} ms > watchdog {self.watchdog_s * 1e3:.3f} ms",
                )
            s = self._sys
            s["cycle_count"](self.cycle_count)
            s["time_s"](self.time_s)
            s["last_cycle_us"](exec_s * 1e6)
            s["max_cycle_us"](self.max_cycle_s * 1e6)
        return exec_s

    def _publish_status(self) -> None:
        s = self._sys
        s["cpu_state"](int(self.state))
        s["diag_code"](int(self.diag_code))
        s["overruns"](self.overruns)
        s["cycle_count"](self.cycle_count)
        s["time_s"](self.time_s)
        s["max_cycle_us"](self.max_cycle_s * 1e6)

    def last_diagnostic(self) -> str:
        """The newest diagnostic-buffer entry (or 'no diagnostic')."""
        return self.diagnostics[-1] if self.diagnostics else "no diagnostic"

    # -- free-running ----------------------------------------------------------------------------
    def start_realtime(self) -> None:
        """Start the wall-clock scan thread (clock: realtime)."""
        if self.clock != "realtime":
            raise PlcError("start_realtime: this PLC is configured with clock: virtual (lock-step)")
        if self._thread is not None:
            return
        self._halt.clear()
        self._thread = threading.Thread(target=self._loop, name=f"plc-{self.config.name}-scan", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        period = self.cycle_time_s
        next_t = t_prev = time.perf_counter()
        while not self._halt.is_set():
            now = time.perf_counter()
            if self.state is CpuState.RUN:
                with self._scan_lock:
                    if self.state is CpuState.RUN:
                        self._scan(now - t_prev if self.cycle_count else period)
                t_prev = now
            next_t += period
            now = time.perf_counter()
            if now > next_t:  # the period is missed: one overrun, and the missed slots are dropped
                if self.state is CpuState.RUN:
                    self.overruns += 1
                    with self.image.lock:
                        self._sys["overruns"](self.overruns)
                next_t += (int((now - next_t) / period) + 1) * period
            self._halt.wait(max(0.0, next_t - time.perf_counter()))

    def close(self) -> None:
        """Stop the scan thread and save retentive memory (when a retain file is configured)."""
        self._halt.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        path = self.config.retain_file
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(self.image.retentive_snapshot(), indent=1))

    def _restore_retain(self) -> None:
        path = self.config.retain_file
        if path is not None and path.is_file():
            for problem in self.image.restore_retentive(json.loads(path.read_text())):
                self.diagnostics.append(f"{path}: {problem}")
