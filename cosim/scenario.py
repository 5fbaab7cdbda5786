"""The scenario file: a typed, documented model of one co-simulation (DESIGN.md, STYLE.md rule 8).

A scenario is YAML; ``load_scenario`` parses it, validates it with pydantic and turns
every pydantic error into a ``cosim.errors.Problem`` that names the file, the field, the
line and the fix, all at once. Checks that need the participants' variables (unknown
names, causality, types, loops) live in ``cosim.checks``; this module imports nothing
heavier than pydantic and yaml (STYLE.md rule 1).
"""

from __future__ import annotations

import difflib
import json
import math
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from cosim.errors import Problem, ScenarioError

Scalar = float | int | bool | str
VariableValue = Scalar | list[Scalar]  # a list: the values of an FMI 3.0 array, row-major
SCHEMA_PATH = Path(__file__).resolve().parent.parent / "scenarios" / "schema.json"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class TransportSpec(_Model):
    """Where a participant runs: in the master's process or behind zenoh."""

    kind: Literal["local", "zenoh"] = Field(
        "local", description="local: called in the master's process; zenoh: served by `cosim serve`."
    )
    endpoint: str | None = Field(
        None, description="zenoh endpoint of the serving process, e.g. tcp/127.0.0.1:7447 (zenoh only)."
    )
    timeout_s: float = Field(
        10.0, gt=0, description="Seconds to wait for a remote reply before the participant counts as dead."
    )

    @model_validator(mode="after")
    def _endpoint_for_zenoh(self) -> TransportSpec:
        if self.kind == "zenoh" and not self.endpoint:
            raise ValueError("transport kind 'zenoh' needs an endpoint, e.g. endpoint: tcp/127.0.0.1:7447")
        return self


class ParticipantSpec(_Model):
    """One participant: what it is, where it comes from, how it starts."""

    name: str = Field(
        ..., pattern=r"^[A-Za-z_][A-Za-z0-9_]*$", description="Unique name; variables are `name.variable`."
    )
    kind: Literal["fmu", "plc", "agent", "python"] = Field(
        ..., description="fmu: an FMI 2/3 co-simulation FMU; plc: a soft-PLC client; agent: a policy; "
        "python: a callable or a factory of a Participant."
    )
    source: str = Field(
        ..., description="fmu: path to a .fmu, or to a pythonfmu .py script built into a cache; "
        "python/agent: `package.module:attr` or `path/file.py:attr`; paths are relative to the file."
    )
    parameters: dict[str, VariableValue] = Field(
        default_factory=dict,
        description="Values of parameters, set before initialisation (an array: a list of its values)."
    )
    start_values: dict[str, VariableValue] = Field(
        default_factory=dict, description="Start values of inputs and states, set before initialisation "
        "(an array: a list of all its values)."
    )
    step_multiple: int = Field(
        1, ge=1, description="Step every n communication steps with n times the step (multi-rate)."
    )
    transport: TransportSpec = Field(
        default_factory=TransportSpec, description="Where the participant runs (local or zenoh)."
    )
    options: dict[str, Any] = Field(
        default_factory=dict, description="Kind-specific settings passed to the participant's factory "
        "(python: `inputs`/`outputs` with start values to wrap a plain f(t, inputs) -> outputs)."
    )


class Connection(_Model):
    """An output of one participant feeding an input of another: to = gain * from + offset."""

    from_: str = Field(
        ..., alias="from", pattern=r"^[^.]+\..+$", description="Source output, `participant.variable`."
    )
    to: str = Field(..., pattern=r"^[^.]+\..+$", description="Target input, `participant.variable`.")
    gain: float = Field(1.0, description="Factor applied to the value on the way (numeric variables only).")
    offset: float = Field(0.0, description="Added after the gain (numeric variables only).")


class Event(_Model):
    """A change of one variable at a time, with the semantics of OSP scenario files.

    ``set`` overrides the variable with ``value`` from ``time`` on; ``bias`` adds
    ``value`` to whatever the variable would otherwise be; ``reset`` removes both.
    """

    time: float = Field(
        ..., ge=0, description="Simulation time in s; acts at the first step that starts at or after it."
    )
    variable: str = Field(..., pattern=r"^[^.]+\..+$", description="`participant.variable` to act on.")
    action: Literal["set", "bias", "reset"] = Field(..., description="set, bias or reset (OSP semantics).")
    value: VariableValue | None = Field(
        None,
        description="The value to set (an array: a list of all its values) or the bias to add (one number, "
        "added to every value of an array); none for reset.",
    )

    @model_validator(mode="after")
    def _value_present(self) -> Event:
        if self.action != "reset" and self.value is None:
            raise ValueError(f"action '{self.action}' needs a value")
        if self.action == "bias" and isinstance(self.value, (bool, str, list)):
            raise ValueError("a bias must be a number (one: an array's bias is added to each of its values)")
        return self


class Recording(_Model):
    """Which variables are written, how often, in which format."""

    variables: list[str] = Field(
        default_factory=list, description="`participant.variable` names; empty records every output."
    )
    every: int = Field(1, ge=1, description="Record every n communication steps (and always at t=0).")
    format: Literal["csv", "hdf5"] = Field("csv", description="Time series format.")


class Scenario(_Model):
    """A complete co-simulation: participants, how they are wired, when things happen, what is kept."""

    name: str = Field(..., pattern=r"^[A-Za-z0-9_.-]+$", description="Name; results go to results/<name>/.")
    description: str = Field("", description="What the scenario shows.")
    start_time: float = Field(0.0, description="Start of the simulation in s.")
    stop_time: float = Field(..., description="End of the simulation in s.")
    step_size: float = Field(..., gt=0, description="Communication step in s.")
    algorithm: Literal["jacobi", "gauss-seidel"] = Field(
        "jacobi", description="jacobi: every participant sees last step's outputs; gauss-seidel: stepped "
        "in the order listed, each sees the outputs of those before it from the same step."
    )
    participants: list[ParticipantSpec] = Field(..., min_length=1, description="The participants.")
    order: list[str] | None = Field(
        None, description="gauss-seidel: the order participants are stepped in, every participant's name "
        "once; each sees the outputs of those before it from the same step. None = the order listed. "
        "Jacobi ignores it."
    )
    connections: list[Connection] = Field(default_factory=list, description="Output -> input wiring.")
    events: list[Event] = Field(default_factory=list, description="Variable changes at times.")
    recording: Recording = Field(default_factory=Recording, description="What is recorded.")
    real_time_factor: float | None = Field(
        None, gt=0, description="Pace to this multiple of wall-clock time; none = as fast as possible."
    )
    seed: int = Field(
        0, description="Given to every participant with a parameter named `seed` that does not set it."
    )

    @field_validator("stop_time")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError("stop_time must be a finite number of seconds")
        return value

    @model_validator(mode="after")
    def _times(self) -> Scenario:
        if self.stop_time <= self.start_time:
            raise ValueError(f"stop_time ({self.stop_time}) must be after start_time ({self.start_time})")
        return self

    @property
    def n_steps(self) -> int:
        """Number of communication steps from start to stop (the last one may end on stop_time)."""
        return max(1, round((self.stop_time - self.start_time) / self.step_size))


# --- loading, with line numbers -------------------------------------------------------------


def _node_lines(node: yaml.Node, path: tuple = (), out: dict | None = None) -> dict[tuple, int]:
    """Map every path (keys and list indices) in a composed YAML tree to its 1-based line."""
    out = {} if out is None else out
    out[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            child = path + (key.value,)
            _node_lines(value, child, out)
            out[child] = key.start_mark.line + 1  # a field's line is its key's, not its value's
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _node_lines(item, path + (i,), out)
    return out


def field_name(path: tuple) -> str:
    """``('connections', 3, 'to')`` -> ``connections[3].to``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


class SourceMap:
    """The file a document came from and the line of each field, for error messages."""

    def __init__(self, file: str, lines: dict[tuple, int]):
        self.file = file
        self.lines = lines

    def where(self, path: tuple) -> str:
        """Field name with the line of the deepest part of the path that exists in the file."""
        for cut in range(len(path), -1, -1):
            line = self.lines.get(tuple(path[:cut]))
            if line is not None:
                return f"{field_name(path)} (line {line})"
        return field_name(path)

    def problem(self, path: tuple, message: str, severity: str = "error") -> Problem:
        """A Problem at ``path`` of this file."""
        return Problem(self.file, self.where(path), message, severity)


def read_yaml(path: Path) -> tuple[Any, SourceMap]:
    """The YAML document of a file and the line of each of its fields; ScenarioError if not YAML."""
    shown = str(path)
    if not path.is_file():
        raise ScenarioError([Problem(shown, "(file)", "no such file; check the path")])
    text = path.read_text(encoding="utf-8")
    try:
        node = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "(file)"
        raise ScenarioError([Problem(shown, where, f"not valid YAML: {exc}")]) from None
    lines = _node_lines(node) if node is not None else {}
    return data, SourceMap(shown, lines)


def _field_names() -> list[str]:
    """Every field name the file format knows (YAML spellings), for 'did you mean'."""
    models = (Scenario, ParticipantSpec, TransportSpec, Connection, Event, Recording)
    return sorted({f.alias or name for m in models for name, f in m.model_fields.items()})


def _fix_hint(err: dict) -> str:
    kind = err["type"]
    if kind == "missing":
        return "required field is missing; add it"
    if kind == "extra_forbidden":
        key = str(err["loc"][-1]) if err["loc"] else ""
        close = difflib.get_close_matches(key, _field_names(), n=1, cutoff=0.75)
        hint = f"did you mean '{close[0]}'? " if close else ""
        return f"unknown field; {hint}remove it or check its spelling (see scenarios/schema.json)"
    if kind == "value_error":  # our own validators: the message is the fix
        return err["msg"].removeprefix("Value error, ")
    if kind == "literal_error":
        return f"{err['msg'].replace('Input should be', 'must be')} (got {err.get('input')!r})"
    return f"{err['msg']} (got {err.get('input')!r})"


def problems_from(exc: ValidationError, source: SourceMap, prefix: tuple = ()) -> list[Problem]:
    """pydantic's errors as Problems naming field, line and fix."""
    problems = []
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        loc = tuple("from" if p == "from_" else p for p in loc)
        problems.append(source.problem(prefix + loc, _fix_hint(err)))
    return problems


def duplicate_names(scenario: Scenario, source: SourceMap) -> list[Problem]:
    """A problem for each participant whose name an earlier one already has."""
    seen: dict[str, int] = {}
    problems = []
    for i, spec in enumerate(scenario.participants):
        if spec.name in seen:
            problems.append(source.problem(
                ("participants", i, "name"),
                f"participant name '{spec.name}' is already used by participants[{seen[spec.name]}]; "
                "give each participant its own name"))
        seen.setdefault(spec.name, i)
    return problems


def order_problems(scenario: Scenario, source: SourceMap, names: list[str] | None = None) -> list[Problem]:
    """A problem for each name in ``order`` that is unknown or repeated, and one for those left out.

    ``names``: the participants' names (default: the scenario's own)."""
    if scenario.order is None:
        return []
    names = [spec.name for spec in scenario.participants] if names is None else names
    problems, seen = [], {}
    for i, name in enumerate(scenario.order):
        if name not in names:
            close = difflib.get_close_matches(name, names, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            problems.append(source.problem(("order", i), f"no participant '{name}' (participants: "
                                           f"{', '.join(names)}){hint}"))
        elif name in seen:
            problems.append(source.problem(("order", i), f"'{name}' is already at order[{seen[name]}]; "
                                           "list each participant once"))
        seen.setdefault(name, i)
    missing = [name for name in dict.fromkeys(names) if name not in seen]
    if missing:
        problems.append(source.problem(("order",), f"participants missing from the order: "
                                       f"{', '.join(missing)}; list every participant once, or remove "
                                       "order to step them in the order listed"))
    return problems


def step_grid_problems(scenario: Scenario, source: SourceMap) -> list[Problem]:
    """A problem if the run is not a whole number of communication steps."""
    span = (scenario.stop_time - scenario.start_time) / scenario.step_size
    if abs(span - round(span)) > 1e-9 * max(1.0, span):
        return [source.problem(("step_size",), f"stop_time - start_time = "
                               f"{scenario.stop_time - scenario.start_time:g} s is not a whole number of "
                               f"steps of {scenario.step_size:g} s; choose a step that divides it")]
    return []


def load_scenario(path: str | Path) -> tuple[Scenario, SourceMap]:
    """Parse and validate a scenario file; raise ``ScenarioError`` with every problem found."""
    path = Path(path)
    data, source = read_yaml(path)
    if not isinstance(data, dict):
        raise ScenarioError([source.problem((), "a scenario is a YAML mapping (name:, stop_time:, ...)")])
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(problems_from(exc, source)) from None
    problems = (duplicate_names(scenario, source) + step_grid_problems(scenario, source)
                + order_problems(scenario, source))
    if problems:
        raise ScenarioError(problems)
    return scenario, source


def with_overrides(scenario: Scenario, overrides: dict[str, Any], where: str = "overrides") -> Scenario:
    """The scenario with top-level fields replaced, validated like a file (schema and step grid)."""
    source = SourceMap(where, {})
    try:
        changed = Scenario.model_validate({**scenario.model_dump(by_alias=True), **overrides})
    except ValidationError as exc:
        raise ScenarioError(problems_from(exc, source)) from None
    if problems := step_grid_problems(changed, source) + order_problems(changed, source):
        raise ScenarioError(problems)
    return changed


def load_participant_spec(path: str | Path) -> ParticipantSpec:
    """Read one participant's YAML (what `cosim serve` serves); paths in it are relative to it."""
    path = Path(path)
    data, source = read_yaml(path)
    if not isinstance(data, dict):
        raise ScenarioError([source.problem((), "a participant file is one YAML mapping (name:, kind:, ...)")
                             ])
    try:
        return ParticipantSpec.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(problems_from(exc, source)) from None


def _absolute_source(source: str, base_dir: Path) -> str:
    """A source naming a file relative to the scenario (`f.fmu`, `f.py:attr`, ...) made absolute."""
    if source.endswith((".py", ".fmu")) or ":" not in source:
        path_text, suffix = source, ""
    else:
        path_text, attr = source.rsplit(":", 1)
        suffix = f":{attr}"
    path = Path(base_dir) / path_text
    return f"{path.resolve()}{suffix}" if path_text and path.is_file() else source


def scenario_to_yaml(scenario: Scenario, base_dir: Path | None = None) -> str:
    """The scenario as run, in the file format (for results/<name>/<time>/scenario.yaml).

    With ``base_dir``, sources that name files are made absolute, so the copy runs from anywhere.
    """
    data = scenario.model_dump(mode="json", by_alias=True)
    if base_dir is not None:
        for spec in data["participants"]:
            spec["source"] = _absolute_source(spec["source"], base_dir)
    return yaml.safe_dump(data, sort_keys=False)


def json_schema() -> str:
    """The JSON Schema of a scenario file, as committed to scenarios/schema.json."""
    schema = Scenario.model_json_schema(by_alias=True)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "dem-cosim scenario"
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


def write_schema(path: Path = SCHEMA_PATH) -> Path:
    """Write the JSON Schema (run after changing the model; a test checks it is current)."""
    path.write_text(json_schema(), encoding="utf-8")
    return path
