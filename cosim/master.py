"""The co-simulation master: fixed communication step, Jacobi or Gauss-Seidel, multi-rate, events.

It knows participants only through the contract in ``cosim.participant``. One
communication step from t to t+dt reads like the FMI sequence:

    events due at t -> inputs from the published outputs (connections, gain, offset, modifiers)
    -> set_inputs -> start_step -> finish_step -> get_outputs -> publish -> record

Jacobi does each phase for all active participants before the next (so remote steps
overlap); Gauss-Seidel runs the whole sequence participant by participant in the order
listed, so each sees the outputs that those before it produced in the same step. A
participant with ``step_multiple`` m steps every m-th communication step by m*dt and
its outputs become visible when its macro step ends (no look-ahead).
"""

from __future__ import annotations

import contextlib
import time as _time
import uuid
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import CosimError, ScenarioError, SimulationError
from cosim.participant import Participant, Value
from cosim.recorders import Recorder
from cosim.scenario import Event, Scenario, SourceMap, load_scenario

_EPS = 1e-9  # relative tolerance on the step grid


@dataclass
class _Modifier:
    """OSP-style manipulation of one variable: an override replaces, a bias adds."""

    override: Value | None = None
    bias: float = 0.0

    def apply(self, value: Value) -> Value:
        value = self.override if self.override is not None else value
        return value + self.bias if self.bias else value


@dataclass
class _Slot:
    """What the master keeps per participant."""

    participant: Participant
    multiple: int
    parameters: dict[str, Value]
    incoming: list[tuple[str, str, str, float, float]] = field(default_factory=list)
    # (source participant, source output, target input, gain, offset)
    base: dict[str, Value] = field(default_factory=dict)  # unconnected inputs: value without modifiers
    dirty: set[str] = field(default_factory=set)  # unconnected inputs to send at the next step
    pending: dict[str, Value] | None = None  # outputs of a macro step not yet due


@dataclass
class RunSummary:
    """What a finished (or failed) run reports."""

    status: str  # "ok" | "failed" | "interrupted"
    steps: int
    sim_time_s: float
    wall_time_s: float
    error: str | None = None

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")


class Cosimulation:
    """A scenario's participants stepped together; also the library API the RL environments use."""

    def __init__(self, scenario: Scenario, participants: Mapping[str, Participant],
                 recorders: Iterable[Recorder] = (), warnings: Iterable = ()):
        self.scenario = scenario
        self.dt = scenario.step_size  # s, communication step
        self.recorders = list(recorders)
        self.warnings = list(warnings)
        self._slots = {spec.name: _Slot(participants[spec.name], spec.step_multiple,
                                        {**spec.parameters, **spec.start_values})
                       for spec in scenario.participants}
        for c in scenario.connections:
            (sp, sv), (dp, dv) = c.from_.split(".", 1), c.to.split(".", 1)
            self._slots[dp].incoming.append((sp, sv, dv, c.gain, c.offset))
        self._record_names = self._recorded(scenario)
        self._events: list[Event] = sorted(scenario.events, key=lambda e: e.time)
        self._modifiers: dict[tuple[str, str], _Modifier] = {}
        self._published: dict[tuple[str, str], Value] = {}
        self._raw: dict[tuple[str, str], Value] = {}
        self._applied: dict[tuple[str, str], Value] = {}  # last value sent to each input
        self.step_index = 0
        self.time = scenario.start_time
        self._ready = False
        self._next_event = 0

    # --- construction --------------------------------------------------------------------------

    @classmethod
    def from_file(cls, path: str | Path, recorders: Iterable[Recorder] = (), run_id: str | None = None,
                  overrides: Callable[[Scenario], Scenario] | None = None) -> Cosimulation:
        """Load, build and check a scenario; raise ScenarioError with every problem found."""
        path = Path(path)
        scenario, source = load_scenario(path)
        if overrides is not None:
            scenario = overrides(scenario)
        return cls.from_scenario(scenario, path.parent, source, recorders, run_id)

    @classmethod
    def from_scenario(cls, scenario: Scenario, base_dir: Path, source: SourceMap | None = None,
                      recorders: Iterable[Recorder] = (), run_id: str | None = None) -> Cosimulation:
        """Build and check an already validated scenario (paths relative to ``base_dir``)."""
        from cosim.build import build_all
        from cosim.checks import check

        source = source or SourceMap(f"{scenario.name}.yaml", {})
        run_id = run_id or f"{scenario.name}-{uuid.uuid4().hex[:8]}"
        participants = build_all(scenario, Path(base_dir), run_id, source)
        problems = check(scenario, participants, source)
        if any(p.severity == "error" for p in problems):
            for p in participants.values():
                p.terminate()
            raise ScenarioError(problems)
        return cls(scenario, participants, recorders, [p for p in problems if p.severity != "error"])

    def _recorded(self, scenario: Scenario) -> list[tuple[str, str]]:
        if scenario.recording.variables:
            return [tuple(v.split(".", 1)) for v in scenario.recording.variables]
        return [(name, v.name) for name, slot in self._slots.items()
                for v in slot.participant.variables() if v.causality == "output"]

    @property
    def participants(self) -> dict[str, Participant]:
        """The participants by name."""
        return {name: slot.participant for name, slot in self._slots.items()}

    @property
    def recorded_names(self) -> list[str]:
        """`p.var` of every recorded column."""
        return [f"{p}.{v}" for p, v in self._record_names]

    # --- initialisation ------------------------------------------------------------------------

    def reset(self) -> dict[str, Value]:
        """(Re)initialise every participant at start_time; return the initial outputs."""
        if self._ready:
            self._terminate_all()
        self.time, self.step_index, self._next_event = self.scenario.start_time, 0, 0
        self._modifiers.clear()
        self._published.clear()
        self._raw.clear()
        self._applied.clear()
        for name, slot in self._slots.items():
            start = self._initial_inputs(name, slot)
            slot.participant.setup(self.time, {**start, **slot.parameters})
            slot.pending = None
            slot.dirty.clear()
            self._publish(name, slot.participant.get_outputs())
        self._ready = True
        for rec in self.recorders:
            rec.open(self.recorded_names)
        self._record()
        return self.outputs()

    def _initial_inputs(self, name: str, slot: _Slot) -> dict[str, Value]:
        """Start values of connected inputs: the source's output if set up already, else its start."""
        start: dict[str, Value] = {}
        variables = {v.name: v for v in slot.participant.variables()}
        for var in variables.values():
            if var.causality == "input":
                slot.base[var.name] = slot.parameters.get(var.name, var.start)
        for sp, sv, dv, gain, offset in slot.incoming:
            value = self._published.get((sp, sv))
            if value is None:
                src = self._slots[sp]
                value = src.parameters.get(sv, next((v.start for v in src.participant.variables()
                                                     if v.name == sv), None))
            if value is not None:
                start[dv] = _scale(value, gain, offset)
            slot.base.pop(dv, None)
        for dv, value in start.items():
            self._applied[(name, dv)] = value
        for dv, value in slot.base.items():
            if value is not None:
                self._applied[(name, dv)] = value
        return start

    # --- one communication step ----------------------------------------------------------------

    def step(self) -> None:
        """Advance every participant by one communication step."""
        if not self._ready:
            raise SimulationError("call reset() before stepping the co-simulation")
        t, k = self.time, self.step_index
        self._apply_events(t)
        active = [(n, s) for n, s in self._slots.items() if k % s.multiple == 0]
        if self.scenario.algorithm == "jacobi":
            for name, slot in active:
                slot.participant.set_inputs(self._inputs_for(name, slot))
            for _, slot in active:
                slot.participant.start_step(t, slot.multiple * self.dt)
            for _, slot in active:
                slot.participant.finish_step()
            for _, slot in active:
                slot.pending = slot.participant.get_outputs()
        else:
            for name, slot in active:
                slot.participant.set_inputs(self._inputs_for(name, slot))
                slot.participant.start_step(t, slot.multiple * self.dt)
                slot.participant.finish_step()
                slot.pending = slot.participant.get_outputs()
                if slot.multiple == 1:
                    self._publish(name, slot.pending)
                    slot.pending = None
        self.step_index = k + 1
        self.time = self.scenario.start_time + self.step_index * self.dt
        for name, slot in self._slots.items():
            if slot.pending is not None and self.step_index % slot.multiple == 0:
                self._publish(name, slot.pending)
                slot.pending = None
        if self.step_index % self.scenario.recording.every == 0 or self.done:
            self._record()

    def _inputs_for(self, name: str, slot: _Slot) -> dict[str, Value]:
        values: dict[str, Value] = {}
        published, modifiers = self._published, self._modifiers
        for sp, sv, dv, gain, offset in slot.incoming:
            value = _scale(published[(sp, sv)], gain, offset)
            mod = modifiers.get((name, dv))
            values[dv] = mod.apply(value) if mod is not None else value
        for dv in slot.dirty:
            mod = modifiers.get((name, dv))
            values[dv] = mod.apply(slot.base[dv]) if mod is not None else slot.base[dv]
        slot.dirty.clear()
        for dv, value in values.items():
            self._applied[(name, dv)] = value
        return values

    def _publish(self, name: str, outputs: Mapping[str, Value]) -> None:
        for var, value in outputs.items():
            key = (name, var)
            self._raw[key] = value
            mod = self._modifiers.get(key)
            self._published[key] = mod.apply(value) if mod is not None else value

    # --- events (OSP semantics: set = override, bias = add, reset = remove both) ---------------

    def _apply_events(self, t: float) -> None:
        events = self._events
        while self._next_event < len(events) and events[self._next_event].time <= t + _EPS * max(1.0, abs(t)):
            event = events[self._next_event]
            self._next_event += 1
            pname, var = event.variable.split(".", 1)
            self.manipulate(pname, var, event.action, event.value)

    def manipulate(self, participant: str, variable: str, action: str, value: Value | None = None) -> None:
        """Apply an event now: ``set`` overrides, ``bias`` adds, ``reset`` removes both."""
        key = (participant, variable)
        mod = self._modifiers.setdefault(key, _Modifier())
        if action == "set":
            mod.override = value
        elif action == "bias":
            mod.bias = float(value)
        elif action == "reset":
            del self._modifiers[key]
        else:
            raise SimulationError(f"unknown action '{action}' for {participant}.{variable}; "
                                  "use set, bias or reset")
        slot = self._slots[participant]
        if key in self._raw:  # an output: consumers and recorders see the modified value at once
            self._publish(participant, {variable: self._raw[key]})
        elif not any(dv == variable for _, _, dv, _, _ in slot.incoming):
            # an unconnected input or a parameter: send it (modified, or back to its base) next step
            if variable not in slot.base:
                start = next((v.start for v in slot.participant.variables() if v.name == variable), None)
                slot.base[variable] = slot.parameters.get(variable, start if start is not None else 0.0)
            slot.dirty.add(variable)

    def set_value(self, name: str, value: Value) -> None:
        """Override ``p.var`` from now on (an RL action, a test): the library twin of a `set` event."""
        pname, _, var = name.partition(".")
        if pname not in self._slots:
            raise SimulationError(f"no participant '{pname}' (participants: {', '.join(self._slots)})")
        self.manipulate(pname, var, "set", value)

    # --- running -------------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """Whether stop_time is reached."""
        return self.step_index >= self.scenario.n_steps

    def advance(self, t: float) -> dict[str, Value]:
        """Step until the simulation time reaches ``t`` (s, rounded to the step grid); return outputs."""
        target = round((t - self.scenario.start_time) / self.dt)
        if not self._ready:
            self.reset()
        while self.step_index < target:
            self.step()
        return self.outputs()

    def outputs(self) -> dict[str, Value]:
        """Every published output as `p.var` -> value (with event modifiers applied)."""
        return {f"{p}.{v}": value for (p, v), value in self._published.items()}

    def value(self, name: str) -> Value:
        """Current value of an output or of an input (the last value sent to it)."""
        key = tuple(name.split(".", 1))
        if key in self._published:
            return self._published[key]
        if key in self._applied:
            return self._applied[key]
        raise SimulationError(f"no value for '{name}' (outputs: {', '.join(self.outputs())})")

    def _record(self) -> None:
        if not self.recorders:
            return
        row = [self._published.get(key, self._applied.get(key, float("nan"))) for key in self._record_names]
        for rec in self.recorders:
            rec.record(self.time, row)

    def run(self, progress: bool = False, real_time_factor: float | None = None,
            on_step: Callable[[Cosimulation], None] | None = None) -> RunSummary:
        """Reset, step to stop_time, close; a failure still closes recorders and participants.

        ``real_time_factor`` (or the scenario's) paces the run to that multiple of wall time.
        Raises the error after cleaning up; the summary is on ``self.summary`` in any case.
        """
        rtf = real_time_factor or self.scenario.real_time_factor
        wall0 = _time.perf_counter()
        status, error = "ok", None
        bar = _progress(self.scenario.n_steps, progress)
        try:
            self.reset()
            while not self.done:
                self.step()
                bar.update(1)
                if rtf:
                    ahead = (self.time - self.scenario.start_time) / rtf - (_time.perf_counter() - wall0)
                    if ahead > 0:
                        _time.sleep(ahead)
                if on_step is not None:
                    on_step(self)
                if bar.n % 50 == 0:
                    wall = _time.perf_counter() - wall0
                    bar.set_postfix(rtf=f"{(self.time - self.scenario.start_time) / max(wall, 1e-9):.3g}")
        except CosimError as exc:
            status, error = "failed", str(exc)
            raise
        except KeyboardInterrupt:
            status, error = "interrupted", "interrupted by the user"
            raise
        finally:
            bar.close()
            self.summary = RunSummary(status, self.step_index, self.time - self.scenario.start_time,
                                      _time.perf_counter() - wall0, error)
            self.close()
        return self.summary

    def close(self) -> None:
        """Close recorders and terminate every participant (each once, failures or not)."""
        for rec in self.recorders:
            rec.close()
        if self._ready:
            self._terminate_all()

    def _terminate_all(self) -> None:
        self._ready = False
        for slot in self._slots.values():
            # one broken participant must not keep the others running
            with contextlib.suppress(Exception):
                slot.participant.terminate()

    def __enter__(self) -> Cosimulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _scale(value: Value, gain: float, offset: float) -> Value:
    if gain == 1.0 and offset == 0.0:
        return value
    return gain * value + offset


def _progress(total: int, enabled: bool):
    """A tqdm bar with ETA, or a silent stand-in when disabled or not on a terminal."""
    import sys

    from tqdm import tqdm

    return tqdm(total=total, disable=not (enabled and sys.stderr.isatty()), unit="step",
                desc="cosim", dynamic_ncols=True, mininterval=0.5)
