"""An FMI 2.0 / 3.0 co-simulation FMU as a participant, over fmpy.

The loop in ``FmuParticipant`` reads like the FMI sequence (STYLE.md rule 3); the
differences between FMI 2 and 3 live in two small adapters, and every FMI call goes
through ``FmuParticipant._call``, the one place that turns a failed status into a
``ParticipantError`` naming participant, call, status and time (rule 4).
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cosim.errors import ParticipantError
from cosim.participant import Participant, Value, Variable

_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter",
              "structuralParameter": "parameter"}
_TYPE = {
    "Real": "Real", "Float64": "Real", "Float32": "Real",
    "Integer": "Integer", "Enumeration": "Integer", "Int8": "Integer", "UInt8": "Integer",
    "Int16": "Integer", "UInt16": "Integer", "Int32": "Integer", "UInt32": "Integer",
    "Int64": "Integer", "UInt64": "Integer", "Boolean": "Boolean", "String": "String",
}
_CAST: dict[str, Callable[[Any], Value]] = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


class _Fmi2:
    """FMI 2.0 co-simulation calls in one vocabulary: (fmpy method, FMI function name)."""

    version = "2.0"

    def __init__(self, md: Any, unzip_dir: str, instance_name: str):
        from fmpy.fmi2 import FMU2Slave

        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.getters = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                        "Boolean": self.fmu.getBoolean, "String": self.fmu.getString}
        self.setters = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                        "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}

    def instantiate(self) -> None:
        self.fmu.instantiate()

    def enter_initialization(self, start_time: float) -> None:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()

    def exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()

    def do_step(self, t: float, dt: float) -> str | None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        return None

    def get_state(self) -> bytes:
        state = self.fmu.getFMUstate()
        try:
            return self.fmu.serializeFMUstate(state)
        finally:
            self.fmu.freeFMUstate(state)

    def set_state(self, blob: bytes) -> None:
        state = self.fmu.deSerializeFMUstate(blob)
        try:
            self.fmu.setFMUstate(state)
        finally:
            self.fmu.freeFMUstate(state)

    def terminate(self) -> None:
        self.fmu.terminate()

    def free(self) -> None:
        self.fmu.freeInstance()

    names = {"instantiate": "fmi2Instantiate", "enter_initialization": "fmi2EnterInitializationMode",
             "exit_initialization": "fmi2ExitInitializationMode", "do_step": "fmi2DoStep",
             "get_state": "fmi2GetFMUstate", "set_state": "fmi2SetFMUstate", "terminate": "fmi2Terminate",
             "free": "fmi2FreeInstance", "get": "fmi2Get{type}", "set": "fmi2Set{type}"}


class _Fmi3(_Fmi2):
    """FMI 3.0 co-simulation calls, same vocabulary as ``_Fmi2``."""

    version = "3.0"

    def __init__(self, md: Any, unzip_dir: str, instance_name: str):
        from fmpy.fmi3 import FMU3Slave

        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.getters = {"Real": self.fmu.getFloat64, "Integer": self.fmu.getInt32,
                        "Boolean": self.fmu.getBoolean, "String": self.fmu.getString}
        self.setters = {"Real": self.fmu.setFloat64, "Integer": self.fmu.setInt32,
                        "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}

    def enter_initialization(self, start_time: float) -> None:
        self.fmu.enterInitializationMode(startTime=start_time)

    def do_step(self, t: float, dt: float) -> str | None:
        _event, terminate, early, last_t = self.fmu.doStep(currentCommunicationPoint=t,
                                                           communicationStepSize=dt)
        if terminate:
            return "the FMU asked to terminate the simulation"
        if early:
            return f"the FMU returned early at t={last_t:.9g} s (early return is not supported)"
        return None

    def get_state(self) -> bytes:
        state = self.fmu.getFMUState()
        try:
            return self.fmu.serializeFMUState(state)
        finally:
            self.fmu.freeFMUState(state)

    def set_state(self, blob: bytes) -> None:
        state = self.fmu.deserializeFMUState(blob)
        try:
            self.fmu.setFMUState(state)
        finally:
            self.fmu.freeFMUState(state)

    names = {key: value.replace("fmi2", "fmi3").replace("FMUstate", "FMUState")
             for key, value in _Fmi2.names.items()}
    names["instantiate"] = "fmi3InstantiateCoSimulation"


def read_model(path: Path) -> Any:
    """The model description of an FMU (no binaries loaded); raises ValueError if not co-simulation."""
    from fmpy import read_model_description

    md = read_model_description(str(path))
    if md.coSimulation is None:
        raise ValueError(f"{path} is not a co-simulation FMU (it has no CoSimulation element)")
    if md.fmiVersion not in ("2.0", "3.0"):
        raise ValueError(f"{path} is FMI {md.fmiVersion}; only FMI 2.0 and 3.0 are supported")
    return md


def fmu_variables(md: Any) -> list[Variable]:
    """Inputs, outputs and parameters of an FMU in the participant vocabulary."""
    out = []
    for v in md.modelVariables:
        causality = _CAUSALITY.get(v.causality)
        kind = _TYPE.get(v.type)
        if causality is None or kind is None or v.shape:
            continue
        start = None
        if v.start is not None:
            start = _parse_start(kind, v.start)
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        out.append(Variable(v.name, causality, kind, unit, start, v.description or "",
                            required=False))
    return out


def _parse_start(kind: str, text: Any) -> Value:
    if not isinstance(text, str):
        return _CAST[kind](text)
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return text


class FmuParticipant(Participant):
    """An FMU stepped through fmpy; FMI 2 or 3 is the adapter's business, not the loop's."""

    def __init__(self, name: str, path: Path):
        self.name = name
        self.path = Path(path)
        self.md = read_model(self.path)
        self._variables = fmu_variables(self.md)
        self._by_name = {v.name: v for v in self.md.modelVariables}
        self._unzip_dir: str | None = None
        self._api: _Fmi2 | None = None
        self._time = 0.0
        outputs = [v for v in self._variables if v.causality == "output"]
        self._out_groups = self._group([v.name for v in outputs])
        self._in_type = {v.name: v.type for v in self._variables if v.causality != "output"}

    def _group(self, names: list[str]) -> list[tuple[str, list[int], list[str]]]:
        groups: dict[str, tuple[list[int], list[str]]] = {}
        for name in names:
            var = self._by_name[name]
            vrs, nms = groups.setdefault(_TYPE[var.type], ([], []))
            vrs.append(var.valueReference)
            nms.append(name)
        return [(kind, vrs, nms) for kind, (vrs, nms) in groups.items()]

    # --- the one checker -----------------------------------------------------------------------

    def _call(self, op: str, fn: Callable[..., Any], *args: Any, kind: str = "") -> Any:
        """Run one FMI call; a failed status or a crash becomes a ParticipantError."""
        from fmpy.fmi1 import FMICallException

        call = self._api.names[op].format(type=kind) if self._api else op
        try:
            result = fn(*args)
        except FMICallException as exc:
            label = ["ok", "warning", "discard", "error", "fatal", "pending"]
            status = label[exc.status] if 0 <= exc.status < len(label) else str(exc.status)
            raise ParticipantError(self.name, call, f"status {status}", self._time) from exc
        except Exception as exc:  # ctypes/fmpy raise plain Exceptions (e.g. failed instantiation)
            raise ParticipantError(self.name, call, f"{type(exc).__name__}: {exc}", self._time) from exc
        return result

    # --- the participant contract --------------------------------------------------------------

    def variables(self) -> list[Variable]:
        return list(self._variables)

    @property
    def direct_feedthrough(self) -> bool:
        """True if the model structure says an output depends directly on an input."""
        inputs = {id(v) for v in self.md.modelVariables if v.causality == "input"}
        return any(dep is not None and any(id(d) in inputs for d in dep)
                   for dep in (o.dependencies for o in self.md.outputs))

    def _open(self) -> None:
        from fmpy import extract

        if self._unzip_dir is None:
            self._unzip_dir = tempfile.mkdtemp(prefix=f"cosim_{self.name}_")
            extract(str(self.path), self._unzip_dir)
        adapter = _Fmi3 if self.md.fmiVersion == "3.0" else _Fmi2
        try:
            self._api = adapter(self.md, self._unzip_dir, self.name)
        except Exception as exc:
            raise ParticipantError(self.name, "load", f"cannot load the FMU's binary: {exc}") from exc
        self._call("instantiate", self._api.instantiate)

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        self._time = start_time
        if self._api is None:
            self._open()
        self._set(parameters)
        self._call("enter_initialization", self._api.enter_initialization, start_time)
        self._call("exit_initialization", self._api.exit_initialization)

    def _set(self, values: Mapping[str, Value]) -> None:
        groups: dict[str, tuple[list[int], list[Value]]] = {}
        for name, value in values.items():
            kind = _TYPE[self._by_name[name].type]
            vrs, vals = groups.setdefault(kind, ([], []))
            vrs.append(self._by_name[name].valueReference)
            vals.append(_CAST[kind](value))
        for kind, (vrs, vals) in groups.items():
            self._call("set", self._api.setters[kind], vrs, vals, kind=kind)

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        if values:
            self._set(values)

    def step(self, t: float, dt: float) -> None:
        self._time = t
        problem = self._call("do_step", self._api.do_step, t, dt)
        if problem:
            raise ParticipantError(self.name, self._api.names["do_step"], problem, t)
        self._time = t + dt

    def get_outputs(self) -> dict[str, Value]:
        out: dict[str, Value] = {}
        for kind, vrs, names in self._out_groups:
            values = self._call("get", self._api.getters[kind], vrs, kind=kind)
            if kind == "Boolean":
                values = [bool(v) for v in values]
            elif kind == "String":
                values = [v.decode() if isinstance(v, bytes) else v for v in values]
            out.update(zip(names, values, strict=True))
        return out

    @property
    def can_save_state(self) -> bool:
        cs = self.md.coSimulation
        return bool(cs.canGetAndSetFMUstate and cs.canSerializeFMUstate)

    def save_state(self) -> bytes:
        if not self.can_save_state:
            return super().save_state()
        return self._call("get_state", self._api.get_state)

    def load_state(self, state: bytes) -> None:
        if not self.can_save_state:
            super().load_state(state)
        self._call("set_state", self._api.set_state, state)

    def terminate(self) -> None:
        """Terminate and free the instance; never raises, also after a failed call."""
        api, self._api = self._api, None
        if api is not None:
            for op in ("terminate", "free"):
                # the instance may already be broken after a failed call: free what we can
                with contextlib.suppress(Exception):
                    getattr(api, op)()
        if self._unzip_dir is not None:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            self._unzip_dir = None
