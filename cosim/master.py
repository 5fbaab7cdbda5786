"""The co-simulation master: fixed communication step, Jacobi or Gauss-Seidel, multi-rate, events.

It knows participants only through the contract in ``cosim.participant``. One
communication step from t to t+dt reads like the FMI sequence:

    events due at t -> inputs from the published outputs (connections, gain, offset, modifiers)
    -> set_inputs -> start_step -> finish_step -> get_outputs -> publish -> record

Jacobi does each phase for all active participants before the next (so remote steps
overlap); Gauss-Seidel runs the whole sequence participant by participant in the scenario's
``order`` (default: as listed), so each sees the outputs that those before it produced in the same step;
consecutive participants of that order of which none reads another's output form a group that
steps like Jacobi (the same results: none of them waits for another). Remote participants that
start together take one zenoh publication (``cosim.transport.fanout``). A
participant with ``step_multiple`` m steps every m-th communication step by m*dt (the
last one cut at stop_time) and its outputs become visible when its macro step ends (no
look-ahead; under Gauss-Seidel, to those after it in that last communication step).
"""

from __future__ import annotations

import contextlib
import copy
import math
import time as _time
import uuid
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from cosim.errors import CosimError, Problem, ScenarioError, SimulationError
from cosim.participant import Participant, Value, Variable
from cosim.recorders import Recorder
from cosim.scenario import Event, Scenario, SourceMap

if TYPE_CHECKING:  # the transport (and zenoh) is imported only for a master with remote participants
    from cosim.transport.fanout import StepFanout

_EPS = 1e-9  # relative tolerance on the step grid


@dataclass
class _Modifier:
    """OSP-style manipulation of one variable: an override replaces, a bias adds."""

    override: Value | None = None
    bias: float = 0.0

    def apply(self, value: Value) -> Value:
        value = self.override if self.override is not None else value
        if not self.bias:
            return value
        return [v + self.bias for v in value] if isinstance(value, list) else value + self.bias


@dataclass
class _Slot:
    """What the master keeps per participant."""

    participant: Participant
    multiple: int
    dt: float  # s, its own step: multiple x the communication step
    parameters: dict[str, Value]
    variables: dict[str, Variable]  # asked once: a remote participant's answer costs a round trip
    outputs: set[str]
    incoming: list[tuple[str, str, str, float, float]] = field(default_factory=list)
    # (source participant, source output, target input, gain, offset)
    plain: list[tuple[str, dict, str]] = field(default_factory=list)  # (input, source's published, output)
    scaled: list[tuple[str, dict, str, float, float]] = field(default_factory=list)
    base: dict[str, Value] = field(default_factory=dict)  # unconnected inputs: value without modifiers
    dirty: set[str] = field(default_factory=set)  # unconnected inputs to send at the next step
    pending: dict[str, Value] | None = None  # outputs of a macro step not yet due
    due: int = 0  # step index at whose end the pending outputs become visible
    fanout: bool = False  # a member of the master's fan-out group of remote participants


@dataclass(frozen=True)
class Snapshot:
    """The complete state of a co-simulation at a communication point (``Cosimulation.snapshot``)."""

    time: float  # s
    step_index: int
    next_event: int
    states: dict[str, bytes]  # participant name -> its save_state()
    master: dict  # published/raw outputs, inputs sent, modifiers, bases, pending outputs (deep copies)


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
                 recorders: Iterable[Recorder] = (), warnings: Iterable[Problem] = ()):
        self.scenario = scenario
        self.dt = scenario.step_size  # s, communication step
        self.recorders = list(recorders)
        self.warnings = list(warnings)
        self._slots: dict[str, _Slot] = {}
        for spec in scenario.participants:
            p = participants[spec.name]
            variables = {v.name: v for v in p.variables()}
            outputs = {n for n, v in variables.items() if v.causality == "output"}
            parameters = {**spec.parameters, **spec.start_values}
            seed = variables.get("seed")
            if "seed" not in parameters and seed is not None and seed.causality == "parameter":
                parameters["seed"] = scenario.seed  # the scenario's seed, unless set per participant
            self._slots[spec.name] = _Slot(p, spec.step_multiple, spec.step_multiple * self.dt,
                                           parameters, variables, outputs)
        # published outputs (modifiers applied), raw outputs and last inputs sent, per participant;
        # the dicts stay the same objects for the whole run, so connections can hold them
        self._pub: dict[str, dict[str, Value]] = {name: {} for name in self._slots}
        self._raw: dict[str, dict[str, Value]] = {name: {} for name in self._slots}
        self._applied: dict[str, dict[str, Value]] = {name: {} for name in self._slots}
        for c in scenario.connections:
            (sp, sv), (dp, dv) = c.from_.split(".", 1), c.to.split(".", 1)
            slot = self._slots[dp]
            slot.incoming.append((sp, sv, dv, c.gain, c.offset))
            if c.gain == 1.0 and c.offset == 0.0:
                slot.plain.append((dv, self._pub[sp], sv))
            else:
                slot.scaled.append((dv, self._pub[sp], sv, c.gain, c.offset))
        # Gauss-Seidel steps in the scenario's order (default: as listed)
        self._order = [(n, self._slots[n]) for n in (scenario.order or self._slots)]
        # Jacobi starts the steps that run elsewhere (an overridden start_step) first, so local
        # participants compute while the remote ones' requests are out
        self._starts_first = [(n, s) for n, s in self._order if _steps_elsewhere(s.participant)]
        self._starts_first += [(n, s) for n, s in self._order if not _steps_elsewhere(s.participant)]
        self._waves = _independent_runs(self._order)  # Gauss-Seidel groups that may step together
        self._fanout = _fanout_group(self._slots)
        self._uniform = all(slot.multiple == 1 for slot in self._slots.values())
        self._jacobi = scenario.algorithm == "jacobi"
        self._record_names = self._recorded(scenario)
        self._events: list[Event] = sorted(scenario.events, key=lambda e: e.time)
        self._in_mods: dict[str, dict[str, _Modifier]] = {name: {} for name in self._slots}
        self._out_mods: dict[str, dict[str, _Modifier]] = {name: {} for name in self._slots}
        self.step_index = 0
        self.time = scenario.start_time
        self._ready = False  # set up and steppable
        self._live = True  # participants may hold resources: close() must terminate them
        self._next_event = 0
        self._next_event_time = math.inf

    # --- construction --------------------------------------------------------------------------

    @classmethod
    def from_file(cls, path: str | Path, recorders: Iterable[Recorder] = (), run_id: str | None = None,
                  overrides: Mapping[str, object] | Callable[[Scenario], Scenario] | None = None
                  ) -> Cosimulation:
        """Load, build and check a scenario; raise ScenarioError with every problem found.

        ``overrides`` replaces top-level fields (``{"stop_time": 30.0}``, validated like the
        file), or is a function from the loaded Scenario to the one to run.
        """
        from cosim.salvage import load_or_explain
        from cosim.scenario import with_overrides

        path = Path(path)
        scenario, source = load_or_explain(path)
        if callable(overrides):
            scenario = overrides(scenario)
        elif overrides:
            scenario = with_overrides(scenario, dict(overrides))
        return cls.from_scenario(scenario, path.parent, source, recorders, run_id)

    @classmethod
    def from_scenario(cls, scenario: Scenario, base_dir: Path, source: SourceMap | None = None,
                      recorders: Iterable[Recorder] = (), run_id: str | None = None,
                      connect_timeout_s: float | None = None) -> Cosimulation:
        """Build and check an already validated scenario (paths relative to ``base_dir``).

        ``connect_timeout_s`` caps the wait for the servers of served participants (see
        ``cosim.build.build_all``)."""
        from cosim.build import build_all
        from cosim.checks import check

        source = source or SourceMap(f"{scenario.name}.yaml", {})
        run_id = run_id or f"{scenario.name}-{uuid.uuid4().hex[:8]}"
        participants = build_all(scenario, Path(base_dir), run_id, source, connect_timeout_s)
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
                for v in slot.variables.values() if v.causality == "output"]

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
        """(Re)initialise every participant at start_time; return the initial outputs.

        A full re-initialisation (terminate, instantiate, initialise): always right, and about
        0.1 s for two pythonfmu FMUs. Where every participant can save its state, taking a
        ``snapshot()`` after the first reset and ``restore()``-ing it is ~50x faster.
        """
        if self._ready:
            self._terminate_all()
        self._live = True
        self.time, self.step_index, self._next_event = self.scenario.start_time, 0, 0
        self._next_event_time = self._events[0].time if self._events else math.inf
        for table in (self._pub, self._raw, self._applied, self._in_mods, self._out_mods):
            for d in table.values():
                d.clear()
        for name, slot in self._slots.items():
            start = self._initial_inputs(name, slot)
            slot.participant.setup(self.time, {**start, **slot.parameters})
            slot.pending = None
            slot.dirty.clear()
            self._publish(name, slot.participant.get_outputs())
        self._ready = True
        known = [self._slots[p].variables.get(v) for p, v in self._record_names]
        types = [var.type if var is not None else "Real" for var in known]
        shapes = [var.shape if var is not None else () for var in known]  # arrays: 2-D / name[k]
        for rec in self.recorders:
            rec.open(self.recorded_names, types, shapes)
        self._record()
        return self.outputs()

    def _initial_inputs(self, name: str, slot: _Slot) -> dict[str, Value]:
        """Start values of connected inputs: the source's output if set up already, else its start."""
        start: dict[str, Value] = {}
        variables = slot.variables
        for var in variables.values():
            if var.causality == "input":
                slot.base[var.name] = slot.parameters.get(var.name, var.start)
        for sp, sv, dv, gain, offset in slot.incoming:
            value = self._pub[sp].get(sv)
            if value is None:
                src = self._slots[sp]
                var = src.variables.get(sv)
                value = src.parameters.get(sv, var.start if var is not None else None)
            if value is not None:
                start[dv] = _scale(value, gain, offset)
            slot.base.pop(dv, None)
        self._applied[name].update(start)
        self._applied[name].update({dv: v for dv, v in slot.base.items() if v is not None})
        return start

    # --- one communication step ----------------------------------------------------------------

    def step(self) -> None:
        """Advance every participant by one communication step."""
        if not self._ready:
            raise SimulationError("call reset() before stepping the co-simulation")
        t, k = self.time, self.step_index
        if self._next_event_time <= t + _EPS * max(1.0, abs(t)):
            self._apply_events(t)
        if self._jacobi:
            order = self._starts_first
            self._step_jacobi(order if self._uniform else [(n, s) for n, s in order if k % s.multiple == 0],
                              k, t)
        else:
            self._step_gauss_seidel(k, t)
        k += 1
        self.step_index = k
        self.time = self.scenario.start_time + k * self.dt
        if not self._uniform:
            for name, slot in self._order:
                if slot.pending is not None and slot.due == k:
                    self._publish(name, slot.pending)
                    slot.pending = None
        if self.recorders and (k % self.scenario.recording.every == 0 or k >= self.scenario.n_steps):
            self._record()

    def _macro_step(self, slot: _Slot, k: int) -> float:
        """The step (s) of a participant starting at step k: its multiple, cut at stop_time."""
        if slot.multiple == 1:
            slot.due = k + 1
            return self.dt
        left = self.scenario.n_steps - k
        n = min(slot.multiple, left) if left > 0 else slot.multiple
        slot.due = k + n
        return n * self.dt

    def _step_jacobi(self, active: list[tuple[str, _Slot]], k: int, t: float) -> None:
        """Every phase for all before the next: remote participants' steps overlap."""
        for name, slot in active:
            slot.participant.set_inputs(self._inputs_for(name, slot))
        self._start_steps(active, k, t)
        for _, slot in active:
            slot.participant.finish_step()
        for name, slot in active:
            outputs = slot.participant.get_outputs()
            if slot.due == k + 1:  # due now; every input of this step was set already
                self._publish(name, outputs)
            else:
                slot.pending = outputs

    def _step_gauss_seidel(self, k: int, t: float) -> None:
        """The whole sequence participant by participant, in the scenario's order.

        Outputs are published as soon as they belong to the end of this communication step, so
        the participants after them use them in this step: at once for a participant stepping
        every step, at the last step of its macro step for one with a step_multiple. A group of
        consecutive participants none of which reads another's output (``_independent_runs``)
        steps at once: its members' inputs do not depend on each other's steps.
        """
        for wave in self._waves:
            active = [(n, s) for n, s in wave if k % s.multiple == 0]
            for name, slot in active:
                slot.participant.set_inputs(self._inputs_for(name, slot))
            self._start_steps(active, k, t)
            for _, slot in active:
                slot.participant.finish_step()
                slot.pending = slot.participant.get_outputs()
            for name, slot in wave:
                if slot.pending is not None and slot.due == k + 1:
                    self._publish(name, slot.pending)
                    slot.pending = None

    def _start_steps(self, active: list[tuple[str, _Slot]], k: int, t: float) -> None:
        """Start the steps of ``active`` (remote ones listed first); those of the fan-out group's
        members go out as one publication."""
        fanout = self._fanout
        if fanout is not None:
            members = [(slot.participant, self._macro_step(slot, k)) for _, slot in active if slot.fanout]
            if members:
                fanout.start(t, members)
        for _, slot in active:
            if fanout is None or not slot.fanout:
                slot.participant.start_step(t, self._macro_step(slot, k))

    def _inputs_for(self, name: str, slot: _Slot) -> dict[str, Value]:
        values = {dv: src[sv] for dv, src, sv in slot.plain}
        for dv, src, sv, gain, offset in slot.scaled:
            values[dv] = _scale(src[sv], gain, offset)
        mods = self._in_mods[name]
        if mods:
            for dv, mod in mods.items():
                if dv in values:
                    values[dv] = mod.apply(values[dv])
        if slot.dirty:
            for dv in slot.dirty:
                mod = mods.get(dv)
                values[dv] = mod.apply(slot.base[dv]) if mod is not None else slot.base[dv]
            slot.dirty.clear()
        self._applied[name].update(values)
        return values

    def _publish(self, name: str, outputs: Mapping[str, Value]) -> None:
        self._raw[name].update(outputs)
        pub = self._pub[name]
        pub.update(outputs)
        mods = self._out_mods[name]
        if mods:
            raw = self._raw[name]
            for var, mod in mods.items():
                if var in raw:
                    pub[var] = mod.apply(raw[var])

    # --- events (OSP semantics: set = override, bias = add, reset = remove both) ---------------

    def _apply_events(self, t: float) -> None:
        events, tol = self._events, _EPS * max(1.0, abs(t))
        while self._next_event < len(events) and events[self._next_event].time <= t + tol:
            event = events[self._next_event]
            self._next_event += 1
            pname, var = event.variable.split(".", 1)
            self.manipulate(pname, var, event.action, event.value)
        more = self._next_event < len(events)
        self._next_event_time = events[self._next_event].time if more else math.inf

    def manipulate(self, participant: str, variable: str, action: str, value: Value | None = None) -> None:
        """Apply an event now: ``set`` overrides, ``bias`` adds, ``reset`` removes both."""
        slot = self._slots[participant]
        is_output = variable in slot.outputs
        mods = (self._out_mods if is_output else self._in_mods)[participant]
        if action == "set":
            mods.setdefault(variable, _Modifier()).override = value
        elif action == "bias":
            mods.setdefault(variable, _Modifier()).bias = float(value)
        elif action == "reset":
            mods.pop(variable, None)
        else:
            raise SimulationError(f"unknown action '{action}' for {participant}.{variable}; "
                                  "use set, bias or reset")
        if is_output:  # consumers and recorders see the modified value at once
            if variable in self._raw[participant]:
                self._publish(participant, {variable: self._raw[participant][variable]})
        elif not any(dv == variable for _, _, dv, _, _ in slot.incoming):
            # an unconnected input or a parameter: send it (modified, or back to its base) next step
            if variable not in slot.base:
                var = slot.variables.get(variable)
                start = var.start if var is not None else None
                slot.base[variable] = slot.parameters.get(variable, start if start is not None else 0.0)
            slot.dirty.add(variable)

    def set_value(self, name: str, value: Value) -> None:
        """Override ``p.var`` from now on (an RL action, a test): the library twin of a `set` event."""
        pname, _, var = name.partition(".")
        if pname not in self._slots:
            raise SimulationError(f"no participant '{pname}' (participants: {', '.join(self._slots)})")
        names = list(self._slots[pname].variables)
        if var not in names:
            raise SimulationError(f"no variable '{var}' on participant '{pname}' "
                                  f"(variables: {', '.join(names)})")
        self.manipulate(pname, var, "set", value)

    # --- snapshots (fast resets for RL, what-if branches) ----------------------------------------

    def snapshot(self) -> Snapshot:
        """Save every participant's state and the master's own; all must support save_state."""
        if not self._ready:
            raise SimulationError("call reset() before taking a snapshot")
        unable = [n for n, slot in self._order if not slot.participant.can_save_state]
        if unable:
            raise SimulationError(f"participants {', '.join(unable)} cannot save their state, so the "
                                  "co-simulation cannot be snapshot; use reset() to start over instead")
        states = {name: slot.participant.save_state() for name, slot in self._order}
        master = copy.deepcopy({
            "pub": self._pub, "raw": self._raw, "applied": self._applied, "in_mods": self._in_mods,
            "out_mods": self._out_mods,
            "slots": {n: (s.base, s.dirty, s.pending, s.due) for n, s in self._order}})
        return Snapshot(self.time, self.step_index, self._next_event, states, master)

    def restore(self, snap: Snapshot) -> dict[str, Value]:
        """Return to a snapshot of this co-simulation; return the outputs there."""
        if not self._ready:
            raise SimulationError("call reset() before restoring a snapshot")
        for name, slot in self._order:
            slot.participant.load_state(snap.states[name])
        saved = copy.deepcopy(snap.master)
        for key in ("pub", "raw", "applied", "in_mods", "out_mods"):
            for name, table in getattr(self, f"_{key}").items():
                table.clear()  # the same dict objects: connections hold them
                table.update(saved[key][name])
        for name, slot in self._order:
            slot.base, slot.dirty, slot.pending, slot.due = saved["slots"][name]
        self.time, self.step_index, self._next_event = snap.time, snap.step_index, snap.next_event
        more = self._next_event < len(self._events)
        self._next_event_time = self._events[self._next_event].time if more else math.inf
        return self.outputs()

    # --- running -------------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """Whether stop_time is reached."""
        return self.step_index >= self.scenario.n_steps

    def advance(self, t: float) -> dict[str, Value]:
        """Step until the simulation time reaches ``t`` (s, rounded to the step grid); return outputs."""
        target = round((t - self.scenario.start_time) / self.dt)
        if target > self.scenario.n_steps:
            raise SimulationError(f"advance({t:g}) goes past stop_time = {self.scenario.stop_time:g} s; "
                                  "raise stop_time in the scenario")
        if not self._ready:
            self.reset()
        if target < self.step_index:
            raise SimulationError(f"advance({t:g}) lies before the current time {self.time:g} s; the "
                                  "co-simulation cannot step back: use reset() or restore(snapshot)")
        while self.step_index < target:
            self.step()
        return self.outputs()

    def outputs(self) -> dict[str, Value]:
        """Every published output as `p.var` -> value (with event modifiers applied)."""
        return {f"{p}.{v}": value for p, pub in self._pub.items() for v, value in pub.items()}

    def value(self, name: str) -> Value:
        """Current value of an output or of an input (the last value sent to it)."""
        pname, _, var = name.partition(".")
        for table in (self._pub, self._applied):
            if var in table.get(pname, {}):
                return table[pname][var]
        raise SimulationError(f"no value for '{name}' (outputs: {', '.join(self.outputs())})")

    def _record(self) -> None:
        if not self.recorders:
            return
        nan = float("nan")
        row = [self._pub[p].get(v, self._applied[p].get(v, nan)) for p, v in self._record_names]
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
                    bar.set_postfix(rtf=f"{(self.time - self.scenario.start_time) / max(wall, 1e-9):.3g}",
                                    refresh=False)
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
        if self._live:
            self._terminate_all()

    def _terminate_all(self) -> None:
        self._ready = self._live = False
        for slot in self._slots.values():
            # one broken participant must not keep the others running
            with contextlib.suppress(Exception):
                slot.participant.terminate()

    def __enter__(self) -> Cosimulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _steps_elsewhere(participant: Participant) -> bool:
    """Whether start_step only sends a request (a remote proxy) rather than stepping here."""
    return type(participant).start_step is not Participant.start_step


def _independent_runs(order: list[tuple[str, _Slot]]) -> list[list[tuple[str, _Slot]]]:
    """``order`` cut into runs of consecutive participants none of which reads another's output
    in the same run (a connection between two members starts a new run); participants that step
    elsewhere come first within a run, so local ones compute while their requests are out."""
    runs: list[list[tuple[str, _Slot]]] = []
    names: set[str] = set()
    for name, slot in order:
        sources = {sp for sp, *_ in slot.incoming}
        if not runs or sources & names:
            runs.append([])
            names = set()
        runs[-1].append((name, slot))
        names.add(name)
    return [[m for m in run if _steps_elsewhere(m[1].participant)] +
            [m for m in run if not _steps_elsewhere(m[1].participant)] for run in runs]


def _fanout_group(slots: Mapping[str, _Slot]) -> StepFanout | None:
    """The fan-out group of the remote participants (``cosim.transport.fanout``), if two or more
    of them are zenoh proxies; its members are marked on their slots."""
    proxies = [s for s in slots.values() if type(s.participant).__module__ == "cosim.transport.zenoh_client"]
    if len(proxies) < 2:  # (and no zenoh import for a master without them)
        return None
    from cosim.transport.fanout import StepFanout

    group = StepFanout.of([slot.participant for slot in slots.values()])
    if group is not None:
        for slot in slots.values():
            slot.fanout = slot.participant in group.members
    return group


def _scale(value: Value, gain: float, offset: float) -> Value:
    if gain == 1.0 and offset == 0.0:
        return value
    return [gain * v + offset for v in value] if isinstance(value, list) else gain * value + offset


def _progress(total: int, enabled: bool) -> tqdm:
    """A tqdm bar with ETA, or a silent stand-in when disabled or not on a terminal."""
    import sys

    return tqdm(total=total, disable=not (enabled and sys.stderr.isatty()), unit="step",
                desc="cosim", dynamic_ncols=True, mininterval=0.5)
