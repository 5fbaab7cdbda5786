"""An FMI 2.0 / 3.0 co-simulation FMU as a participant, over fmpy.

The loop in ``FmuParticipant`` reads like the FMI sequence (STYLE.md rule 3); the
differences between FMI 2 and 3 live in two small adapters, and every FMI call goes
through ``FmuParticipant._call``, the one place that turns a failed status into a
``ParticipantError`` naming participant, call, status and time (rule 4).
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import logging
import math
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
_STATE_TOKEN = b"cosim-fmu-state:"  # save_state of an FMU that cannot serialize: a kept state's number
_LOG_KEPT = 8  # FMU messages (warning and worse) kept to explain the next failed call
_logger = logging.getLogger(__name__)


def _status(exc: Exception) -> int:
    """The FMI status of a failed fmpy call (fmpy raises FMICallException for error and worse)."""
    from fmpy.fmi1 import FMICallException

    if isinstance(exc, FMICallException):
        return exc.status
    raise exc


class _FmiAdapter:
    """FMI 2.0 and 3.0 co-simulation calls in one vocabulary: what both share.

    Cold calls (instantiate, initialise, state, terminate) go through fmpy's methods. The
    per-step calls are closures over fmpy's ctypes functions with preallocated arrays,
    returning the raw FMI status for ``FmuParticipant`` to check: fmpy's methods allocate
    new ctypes arrays on every call, which costs more than a small FMU's doStep. A subclass
    names fmpy's slave class, the C type names and state methods of its version, and
    supplies instantiate, enter_initialization and the stepper.
    """

    version: str
    prefix: str  # of the C functions: fmi2, fmi3
    ctypes: dict[str, Any]  # FMI type of a variable -> ctypes type of its values
    cname: dict[str, str]  # FMI type of a variable -> C type name (fmi2GetReal, fmi3GetFloat32, ...)
    counts_values = False  # FMI 3 get/set functions take the number of values after the values
    state_methods: tuple[str, str, str, str, str]  # fmpy: get, serialize, deserialize, set, free state
    names: dict[str, str]  # our call -> the FMI function it makes, for error messages

    def __init__(self, md: Any, unzip_dir: str, instance_name: str):
        self.fmu = self._slave_class()(guid=md.guid, unzipDirectory=unzip_dir,
                                       modelIdentifier=md.coSimulation.modelIdentifier,
                                       instanceName=instance_name)

    @staticmethod
    def _slave_class() -> type:
        raise NotImplementedError

    def exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()

    # --- per-step closures: each returns the FMI status (and values, for getters) --------------

    def _args(self, kind: str, vrs: list[int], n_values: int | None) -> tuple[Any, tuple]:
        """The value buffer and the argument tuple of a get/set of these value references
        (``n_values``: all their values together, more than ``len(vrs)`` for an array, FMI 3)."""
        n = len(vrs)
        n_values = n if n_values is None else n_values
        buf = (self.ctypes[kind] * n_values)()
        args = (self.fmu.component, (ctypes.c_uint * n)(*vrs), n, buf)
        return buf, args + (n_values,) if self.counts_values else args

    def _fn(self, op: str, kind: str) -> Callable:
        return self.fmu._functions[f"{self.prefix}{op}{self.cname[kind]}"]

    def setter(self, kind: str, vrs: list[int], n_values: int | None = None) -> Callable[[list[Value]], int]:
        if kind not in self.ctypes:
            return self._slow_setter(kind, vrs)
        f, (buf, args) = self._fn("Set", kind), self._args(kind, vrs, n_values)

        def set_values(values: list[Value]) -> int:
            buf[:] = values
            return f(*args)

        return set_values

    def getter(self, kind: str, vrs: list[int],
               n_values: int | None = None) -> Callable[[], tuple[int, list[Value]]]:
        if kind not in self.ctypes:
            return self._slow_getter(kind, vrs)
        f, (buf, args) = self._fn("Get", kind), self._args(kind, vrs, n_values)
        return lambda: (f(*args), buf[:])

    def _slow_setter(self, kind: str, vrs: list[int]) -> Callable[[list[Value]], int]:
        fn = getattr(self.fmu, f"set{self.cname[kind]}")

        def set_values(values: list[Value]) -> int:
            try:
                fn(vrs, values)
            except Exception as exc:
                return _status(exc)
            return 0

        return set_values

    def _slow_getter(self, kind: str, vrs: list[int]) -> Callable[[], tuple[int, list[Value]]]:
        fn = getattr(self.fmu, f"get{self.cname[kind]}")

        def get_values() -> tuple[int, list[Value]]:
            try:
                values = fn(vrs)
            except Exception as exc:
                return _status(exc), []
            return 0, [v.decode() if isinstance(v, bytes) else v for v in values]

        return get_values

    # --- state and the end ---------------------------------------------------------------------

    def keep_state(self) -> Any:
        """A handle of the FMU's state, kept in the FMU (for FMUs that cannot serialize it)."""
        return getattr(self.fmu, self.state_methods[0])()

    def restore_kept(self, handle: Any) -> None:
        getattr(self.fmu, self.state_methods[3])(handle)

    def free_kept(self, handle: Any) -> None:
        getattr(self.fmu, self.state_methods[4])(handle)

    def get_state(self) -> bytes:
        get, serialize, _, _, free = (getattr(self.fmu, m) for m in self.state_methods)
        state = get()
        try:
            return serialize(state)
        finally:
            free(state)

    def set_state(self, blob: bytes) -> None:
        _, _, deserialize, set_, free = (getattr(self.fmu, m) for m in self.state_methods)
        state = deserialize(blob)
        try:
            set_(state)
        finally:
            free(state)

    def terminate(self) -> None:
        self.fmu.terminate()

    def free(self) -> None:
        self.fmu.freeInstance()


class _Fmi2(_FmiAdapter):
    """FMI 2.0: fmpy's FMU2Slave, logging through fmi2CallbackFunctions."""

    version = "2.0"
    prefix = "fmi2"
    ctypes = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Enumeration": ctypes.c_int,
              "Boolean": ctypes.c_int}
    cname = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
             "String": "String"}
    state_methods = ("getFMUstate", "serializeFMUstate", "deSerializeFMUstate", "setFMUstate",
                     "freeFMUstate")
    names = {"instantiate": "fmi2Instantiate", "enter_initialization": "fmi2EnterInitializationMode",
             "exit_initialization": "fmi2ExitInitializationMode", "do_step": "fmi2DoStep",
             "get_state": "fmi2GetFMUstate", "set_state": "fmi2SetFMUstate", "terminate": "fmi2Terminate",
             "free": "fmi2FreeInstance", "get": "fmi2Get{type}", "set": "fmi2Set{type}"}

    @staticmethod
    def _slave_class() -> type:
        from fmpy.fmi2 import FMU2Slave

        return FMU2Slave

    def instantiate(self, log: Callable[[int, str], None]) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        def logger(_env: Any, _name: bytes, status: int, _category: bytes, message: bytes) -> None:
            log(status, message.decode("utf-8", "replace") if message else "")

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # fmpy's C proxy formats the printf-style arguments of the FMU's messages
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # noqa: BLE001 - without the proxy messages arrive unformatted, still useful
            pass
        self._callbacks = callbacks  # kept alive as long as the instance
        self.fmu.instantiate(callbacks=callbacks, loggingOn=True)

    def enter_initialization(self, start_time: float) -> None:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()

    def stepper(self, no_set_prior: bool) -> Callable[[float, float], int | str]:
        f, comp, flag = self.fmu._functions["fmi2DoStep"], self.fmu.component, int(no_set_prior)
        return lambda t, dt: f(comp, t, dt, flag)


class _Fmi3(_FmiAdapter):
    """FMI 3.0: fmpy's FMU3Slave; each FMI type through its own get/set (fmi3GetFloat32, fmi3GetInt8,
    ..., enumerations as Int64); doStep reports early return."""

    version = "3.0"
    prefix = "fmi3"
    ctypes = {"Float64": ctypes.c_double, "Float32": ctypes.c_float, "Int8": ctypes.c_int8,
              "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16,
              "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32, "Int64": ctypes.c_int64,
              "UInt64": ctypes.c_uint64, "Enumeration": ctypes.c_int64, "Boolean": ctypes.c_bool}
    cname = {**{fmi_type: fmi_type for fmi_type in ctypes}, "Enumeration": "Int64", "String": "String"}
    counts_values = True
    state_methods = ("getFMUState", "serializeFMUState", "deserializeFMUState", "setFMUState",
                     "freeFMUState")
    names = {key: value.replace("fmi2", "fmi3").replace("FMUstate", "FMUState")
             for key, value in _Fmi2.names.items()}
    names["instantiate"] = "fmi3InstantiateCoSimulation"

    @staticmethod
    def _slave_class() -> type:
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave

    def instantiate(self, log: Callable[[int, str], None]) -> None:
        def log_message(_env: Any, status: int, _category: bytes, message: bytes) -> None:
            log(status, message.decode("utf-8", "replace") if message else "")

        self.fmu.instantiate(loggingOn=True, logMessage=log_message)

    def enter_initialization(self, start_time: float) -> None:
        self.fmu.enterInitializationMode(startTime=start_time)

    def stepper(self, no_set_prior: bool) -> Callable[[float, float], int | str]:
        f, comp = self.fmu._functions["fmi3DoStep"], self.fmu.component
        event, terminate, early, last_t = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(),
                                           ctypes.c_double())
        refs = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last_t))

        def do_step(t: float, dt: float) -> int | str:
            status = f(comp, t, dt, no_set_prior, *refs)
            if status > 1:
                return status
            if terminate.value:
                return "the FMU asked to terminate the simulation"
            if early.value:
                return f"the FMU returned early at t={last_t.value:.9g} s (early return is not supported)"
            return status

        return do_step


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
    """Inputs, outputs and parameters of an FMU in the participant vocabulary.

    FMI 3.0 arrays of numbers and Booleans are variables with a ``shape`` (their dimensions, as
    fmpy resolved them from the model description) and a flat row-major list as value; String
    arrays are left out (no recorder or connection takes them).
    """
    out = []
    for v in md.modelVariables:
        causality = _CAUSALITY.get(v.causality)
        kind = _TYPE.get(v.type)
        shape = tuple(v.shape or ())
        if causality is None or kind is None or (shape and kind == "String"):
            continue
        start = None
        if v.start is not None:
            start = _parse_array_start(kind, v.start, shape) if shape else _parse_start(kind, v.start)
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        out.append(Variable(v.name, causality, kind, unit, start, v.description or "",
                            required=False, shape=shape))
    return out


def _parse_array_start(kind: str, text: Any, shape: tuple[int, ...]) -> list[Value]:
    """An array's start: FMI 3.0 lists its values separated by spaces; one value fills the array."""
    values = [_parse_start(kind, item) for item in str(text).split()]
    size = math.prod(shape)
    return values * size if len(values) == 1 else values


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
        self._kind = {v.name: v.type for v in self._variables}  # Real, Integer, Boolean, String
        self._fmi_type = {v.name: v.type for v in self.md.modelVariables}  # Float32, Int8, ... in FMI 3
        self._size = {v.name: v.size for v in self._variables if v.shape}  # array variables only
        self._unzip_dir: str | None = None
        self._api: _FmiAdapter | None = None
        self._time = 0.0
        self._outputs = [v.name for v in self._variables if v.causality == "output"]
        self._get_plan: list[tuple[str, Callable, list[str]]] = []
        self._set_plans: dict[tuple[str, ...], list[tuple[str, Callable, list[int], tuple | None]]] = {}
        self._do_step: Callable[[float, float], int | str] | None = None
        self._log: collections.deque[tuple[int, str]] = collections.deque(maxlen=_LOG_KEPT)
        self._handles: list[Any] = []  # FMU states kept for save_state tokens (no serialization)
        self._generation = 0  # instances so far: tokens of an earlier instance are refused

    def _on_log(self, status: int, message: str) -> None:
        """The FMU's own messages: warnings and worse are kept for the next error, and logged."""
        if status >= 1:
            self._log.append((status, message.strip()))
            # errors show up in the ParticipantError of the failed call; warnings only here
            _logger.log(logging.WARNING if status == 1 else logging.INFO, "%s: %s", self.name, message)
        else:
            _logger.debug("%s: %s", self.name, message)

    # --- the one checker -----------------------------------------------------------------------

    def _failure(self, op: str, result: int | str | Exception, kind: str = "") -> ParticipantError:
        """The ParticipantError for a failed FMI call: a bad status, a message, or an exception."""
        call = self._api.names[op].format(type=self._api.cname.get(kind, kind)) if self._api else op
        if isinstance(result, Exception):
            try:
                result = _status(result)
            except Exception as exc:  # ctypes/fmpy raise plain Exceptions (e.g. failed instantiation)
                return ParticipantError(self.name, call, f"{type(exc).__name__}: {exc}", self._time)
        if isinstance(result, str):
            return ParticipantError(self.name, call, result, self._time)
        label = ["ok", "warning", "discard", "error", "fatal", "pending"]
        status = label[result] if 0 <= result < len(label) else f"illegal return code {result}"
        said = "; ".join(message for level, message in self._log if level >= 2)
        self._log.clear()
        detail = f"status {status}" + (f"; the FMU logged: {said}" if said else "")
        return ParticipantError(self.name, call, detail, self._time)

    def _call(self, op: str, fn: Callable[..., Any], *args: Any) -> Any:
        """Run one cold FMI call through fmpy; any failure becomes a ParticipantError."""
        try:
            return fn(*args)
        except Exception as exc:
            raise self._failure(op, exc) from exc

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
        self._call("instantiate", self._api.instantiate, self._on_log)
        self._generation += 1
        self._get_plan = [(kind, self._api.getter(kind, vrs, n_values), names)
                          for kind, vrs, names, n_values in self._groups(self._outputs)]
        self._set_plans = {}
        # an FMU whose state we may restore must not drop its history (noSetFMUStatePriorToCurrentPoint)
        self._do_step = self._api.stepper(no_set_prior=not self.can_save_state)

    def _groups(self, names: list[str]) -> list[tuple[str, list[int], list[str], int | None]]:
        """One FMI get/set per FMI type for the scalars, and one per array (``n_values``: its size)."""
        groups: dict[str, tuple[list[int], list[str]]] = {}
        arrays = []
        for name in names:
            vr = self._by_name[name].valueReference
            if name in self._size:
                arrays.append((self._fmi_type[name], [vr], [name], self._size[name]))
                continue
            vrs, nms = groups.setdefault(self._fmi_type[name], ([], []))
            vrs.append(vr)
            nms.append(name)
        return [(kind, vrs, nms, None) for kind, (vrs, nms) in groups.items()] + arrays

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        self._time = start_time
        if self._api is None:
            self._open()
        self.set_inputs(parameters)
        self._call("enter_initialization", self._api.enter_initialization, start_time)
        self._call("exit_initialization", self._api.exit_initialization)

    def _set_plan(self, key: tuple[str, ...]) -> list[tuple[str, Callable, list[int], tuple | None]]:
        unknown = [name for name in key if name not in self._kind]
        if unknown:
            settable = ", ".join(v.name for v in self._variables if v.causality != "output")
            raise ParticipantError(self.name, "set", f"no variable {', '.join(map(repr, unknown))} "
                                   f"(inputs and parameters: {settable})", self._time)
        position = {name: i for i, name in enumerate(key)}
        plan = [(kind, self._api.setter(kind, vrs, n_values), [position[n] for n in names], self._range(kind))
                for kind, vrs, names, n_values in self._groups(list(key))]
        self._set_plans[key] = plan
        return plan

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        if not values:
            return
        key = tuple(values)
        plan = self._set_plans.get(key) or self._set_plan(key)
        vals = list(values.values())
        for kind, setter, index, limits in plan:
            group = vals if len(plan) == 1 else [vals[i] for i in index]
            if key[index[0]] in self._size:
                group = self._array_values(key[index[0]], group[0])
            if _TYPE[kind] != "Real":
                group = [_CAST[_TYPE[kind]](v) for v in group]
                if limits is not None:
                    self._check_range(kind, limits, group, [key[i] for i in index])
            try:
                status = setter(group)
            except Exception as exc:
                raise self._failure("set", exc, kind) from exc
            if status and status != 1:
                raise self._failure("set", status, kind)

    def _range(self, fmi_type: str) -> tuple[int, int] | None:
        """(lowest, highest) value of an integer FMI type as the FMU's C type holds it; None otherwise."""
        if _TYPE[fmi_type] != "Integer" or fmi_type not in self._api.ctypes:
            return None
        c_type = self._api.ctypes[fmi_type]
        bits = 8 * ctypes.sizeof(c_type)
        return (0, 2**bits - 1) if c_type(-1).value > 0 else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)

    def _check_range(self, fmi_type: str, limits: tuple[int, int], values: list[Value],
                     names: list[str]) -> None:
        """Refuse an integer that the variable's FMI type cannot hold (ctypes would wrap it silently)."""
        low, high = limits
        for i, value in enumerate(values):
            if not low <= value <= high:
                name = names[0] if len(names) == 1 else names[i]
                raise ParticipantError(self.name, "set", f"{value} is outside the range of '{name}' "
                                       f"({fmi_type}: {low} to {high})", self._time)

    def _array_values(self, name: str, value: Any) -> list[Value]:
        """The flat values for an array variable; a wrong count is refused, naming the variable."""
        try:
            flat = list(value.ravel().tolist() if hasattr(value, "ravel") else value)
        except TypeError:
            flat = None
        if flat is None or len(flat) != self._size[name]:
            got = f"{len(flat)} values" if flat is not None else f"{type(value).__name__} {value!r}"
            raise ParticipantError(self.name, "set", f"array '{name}' takes {self._size[name]} values "
                                   f"(shape {self._by_name[name].shape}); got {got}", self._time)
        return flat

    def step(self, t: float, dt: float) -> None:
        self._time = t
        try:
            result = self._do_step(t, dt)
        except Exception as exc:
            raise self._failure("do_step", exc) from exc
        if result and result != 1:
            raise self._failure("do_step", result)
        self._time = t + dt

    def get_outputs(self) -> dict[str, Value]:
        out: dict[str, Value] = {}
        for kind, getter, names in self._get_plan:
            try:
                status, values = getter()
            except Exception as exc:
                raise self._failure("get", exc, kind) from exc
            if status and status != 1:
                raise self._failure("get", status, kind)
            if kind == "Boolean":
                values = [bool(v) for v in values]
            if names[0] in self._size:
                out[names[0]] = values  # an array: its values are one value
            else:
                out.update(zip(names, values, strict=True))
        return out

    @property
    def can_save_state(self) -> bool:
        return bool(self.md.coSimulation.canGetAndSetFMUstate)

    def save_state(self) -> bytes:
        """The serialized FMU state; an FMU that cannot serialize gives a token for a kept state.

        A token is valid for this instance until terminate (it is then freed): enough for
        snapshots and roll-backs in one run, in this process or in the serving one.
        """
        if not self.can_save_state:
            return super().save_state()
        if self.md.coSimulation.canSerializeFMUstate:
            return self._call("get_state", self._api.get_state)
        self._handles.append(self._call("get_state", self._api.keep_state))
        return _STATE_TOKEN + f"{self._generation}:{len(self._handles) - 1}".encode()

    def load_state(self, state: bytes) -> None:
        if not self.can_save_state:
            super().load_state(state)
        if not state.startswith(_STATE_TOKEN):
            self._call("set_state", self._api.set_state, state)
            return
        generation, index = (int(x) for x in state[len(_STATE_TOKEN):].decode().split(":"))
        if generation != self._generation or index >= len(self._handles):
            raise ParticipantError(self.name, self._api.names["set_state"], "this FMU cannot serialize its "
                                   "state, so it loads only states it saved since its last setup", self._time)
        self._call("set_state", self._api.restore_kept, self._handles[index])

    def terminate(self) -> None:
        """Terminate and free the instance; never raises, also after a failed call."""
        api, self._api = self._api, None
        handles, self._handles = self._handles, []
        if api is not None:
            for handle in handles:
                with contextlib.suppress(Exception):
                    api.free_kept(handle)
            for op in ("terminate", "free"):
                # the instance may already be broken after a failed call: free what we can
                with contextlib.suppress(Exception):
                    getattr(api, op)()
        if self._unzip_dir is not None:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            self._unzip_dir = None
