"""Python participants: a factory returning a Participant, or a plain function wrapped.

``source`` names an attribute, either ``package.module:attr`` (imported) or
``path/to/file.py:attr`` (loaded from the file, relative to the scenario). If the spec's
options declare ``inputs`` and ``outputs`` (name -> start value; a list declares an array of
that many values), the attribute is a plain
callable ``f(t, inputs) -> outputs`` and is wrapped in ``FunctionParticipant``; otherwise
it is called with the remaining options as keywords and must return a ``Participant``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cosim.errors import ParticipantError
from cosim.participant import Participant, Value, Variable

_KIND = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}


def resolve_attr(source: str, base_dir: Path) -> Any:
    """Import ``module:attr`` or load ``file.py:attr``; raise ValueError saying what is wrong."""
    if ":" not in source:
        raise ValueError(f"source '{source}' must be 'package.module:attr' or 'path/file.py:attr'")
    where, attr = source.rsplit(":", 1)
    if where.endswith(".py"):
        path = (base_dir / where).resolve()
        if not path.is_file():
            raise ValueError(f"file not found: {path}")
        # The module name carries a hash of the path so two files called alike never collide.
        name = f"cosim_user_{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"
        module = sys.modules.get(name)
        if module is None:
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except Exception:
                del sys.modules[name]
                raise
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as exc:
            raise ValueError(f"cannot import module '{where}': {exc}") from exc
    if not hasattr(module, attr):
        names = ", ".join(n for n in dir(module) if not n.startswith("_"))
        raise ValueError(f"'{where}' has no attribute '{attr}' (it has: {names})")
    return getattr(module, attr)


def _declared(name: str, causality: str, start: Value) -> Variable:
    """A variable declared by its start value: a list declares an array of that many values."""
    if isinstance(start, list):
        kind = _KIND.get(type(start[0]), "Real") if start else "Real"
        return Variable(name, causality, kind, start=list(start), shape=(len(start),))  # type: ignore[arg-type]
    return Variable(name, causality, _KIND.get(type(start), "Real"), start=start)  # type: ignore[arg-type]


class FunctionParticipant(Participant):
    """A plain ``f(t, inputs) -> outputs`` as a participant (glue and tests).

    At each step from t to t+dt it calls ``f(t + dt, inputs)`` with the inputs held over the
    step, so its outputs belong to the end of the step like an FMU's; parameters are
    passed as ``inputs`` too. Outputs depend directly on inputs (direct feedthrough).
    """

    direct_feedthrough = True

    def __init__(self, name: str, function: Callable[[float, dict[str, Value]], Mapping[str, Value]],
                 inputs: Mapping[str, Value], outputs: Mapping[str, Value],
                 parameters: Mapping[str, Value] | None = None):
        self.name = name
        self.function = function
        self._start = {"input": dict(inputs), "output": dict(outputs), "parameter": dict(parameters or {})}
        self._inputs: dict[str, Value] = {}
        self._outputs: dict[str, Value] = {}

    def variables(self) -> list[Variable]:
        return [_declared(n, causality, v)
                for causality, values in self._start.items() for n, v in values.items()]

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        self._inputs = {**self._start["parameter"], **self._start["input"], **parameters}
        self._outputs = dict(self._start["output"])
        outputs = {k: v for k, v in parameters.items() if k in self._outputs}
        self._outputs.update(outputs)

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        self._inputs.update(values)

    def step(self, t: float, dt: float) -> None:
        try:
            result = self.function(t + dt, dict(self._inputs))
        except Exception as exc:
            raise ParticipantError(self.name, "function", f"{type(exc).__name__}: {exc}", t) from exc
        unknown = set(result) - set(self._outputs)
        if unknown:
            raise ParticipantError(self.name, "function", f"returned undeclared outputs {sorted(unknown)} "
                                   f"(declared: {sorted(self._outputs)}); declare them in options.outputs", t)
        self._outputs.update(result)

    def get_outputs(self) -> dict[str, Value]:
        return dict(self._outputs)

    @property
    def can_save_state(self) -> bool:
        return True

    def save_state(self) -> bytes:
        import pickle

        return pickle.dumps((self._inputs, self._outputs))

    def load_state(self, state: bytes) -> None:
        import pickle

        self._inputs, self._outputs = pickle.loads(state)


def build_python(name: str, source: str, options: Mapping[str, Any], base_dir: Path) -> Participant:
    """Build a python participant; raise ValueError with a message fit for the `source` field."""
    target = resolve_attr(source, base_dir)
    opts = dict(options)
    if "inputs" in opts or "outputs" in opts:
        if not callable(target):
            raise ValueError(f"'{source}' is not callable; it must be f(t, inputs) -> outputs")
        return FunctionParticipant(name, target, opts.pop("inputs", {}) or {}, opts.pop("outputs", {}) or {},
                                   opts.pop("parameters", {}) or {})
    participant = target(**opts)
    if not isinstance(participant, Participant):
        raise ValueError(f"'{source}' returned {type(participant).__name__}, not a Participant; return one, "
                         "or declare options.inputs and options.outputs to wrap a plain function")
    participant.name = name
    return participant
