"""Every problem of a scenario at once, even when its schema is broken (STYLE.md rule 7).

``load_scenario`` stops at schema problems: without a valid model nothing can be built.
``problems_of_file`` goes on: it repairs a copy of the document (the broken entries left
out, broken settings replaced by placeholders), builds and checks what remains, and maps
every problem back to the field and line of the original file. A connection, event or
recorded variable that refers to a broken participant is left out silently: it would
only echo that participant's problem.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from cosim.errors import Problem, ScenarioError
from cosim.scenario import (
    Scenario,
    SourceMap,
    duplicate_names,
    order_problems,
    problems_from,
    read_yaml,
    step_grid_problems,
)

_LISTS = ("participants", "connections", "events")
_TIMES = {"start_time": 0.0, "stop_time": 1.0, "step_size": 1.0}  # placeholders: s


class RemappedSource(SourceMap):
    """A SourceMap for a repaired copy: list indices of the copy become those of the file."""

    def __init__(self, source: SourceMap, maps: dict[str, list[int]]):
        super().__init__(source.file, source.lines)
        self.maps = maps

    def problem(self, path: tuple, message: str, severity: str = "error") -> Problem:
        if len(path) >= 2 and path[0] in self.maps and isinstance(path[1], int):
            path = (path[0], self.maps[path[0]][path[1]], *path[2:])
        elif len(path) >= 3 and path[:2] == ("recording", "variables") and isinstance(path[2], int):
            path = ("recording", "variables", self.maps["recording.variables"][path[2]], *path[3:])
        return super().problem(path, message, severity)


def _bad_entries(repaired: dict, errors: list[dict]) -> tuple[dict[str, set[int]], bool]:
    """Mark broken list entries and replace broken settings; return (bad indices, times replaced)."""
    bad: dict[str, set[int]] = {name: set() for name in _LISTS}
    times_replaced = False
    for err in errors:
        loc = err["loc"]
        top = loc[0] if loc else None
        if top in _LISTS and len(loc) > 1 and isinstance(loc[1], int):
            bad[top].add(loc[1])
        elif top in _LISTS:
            repaired[top] = []
        elif top is None or top in _TIMES:
            repaired.update(_TIMES)
            times_replaced = True
        elif top == "name":
            repaired["name"] = "scenario"
        else:  # recording, algorithm, unknown fields, ...: their defaults
            repaired.pop(top, None)
    return bad, times_replaced


def _refers_to(value: Any, names: set[str]) -> bool:
    return isinstance(value, str) and value.split(".", 1)[0] in names


def repair(data: dict, errors: list[dict], extra_bad: dict[str, set[int]] | None = None
           ) -> tuple[dict, dict[str, list[int]], bool]:
    """A copy of ``data`` without what ``errors`` blame, and index maps back to ``data``."""
    repaired = copy.deepcopy(data)
    bad, times_replaced = _bad_entries(repaired, errors)
    for name, indices in (extra_bad or {}).items():
        bad[name] |= indices
    parts = repaired.get("participants") if isinstance(repaired.get("participants"), list) else []
    broken = {p.get("name") for i, p in enumerate(parts) if i in bad["participants"] and isinstance(p, dict)}
    for section, keys in (("connections", ("from", "to")), ("events", ("variable",))):
        items = repaired.get(section)
        for i, item in enumerate(items if isinstance(items, list) else []):
            if isinstance(item, dict) and any(_refers_to(item.get(k), broken) for k in keys):
                bad[section].add(i)
    maps: dict[str, list[int]] = {}
    for section in _LISTS:
        items = repaired.get(section)
        if isinstance(items, list):
            maps[section] = [i for i in range(len(items)) if i not in bad[section]]
            repaired[section] = [items[i] for i in maps[section]]
    recording = repaired.get("recording")
    if isinstance(recording, dict) and isinstance(recording.get("variables"), list):
        names = recording["variables"]
        maps["recording.variables"] = [i for i, v in enumerate(names) if not _refers_to(v, broken)]
        recording["variables"] = [names[i] for i in maps["recording.variables"]]
    return repaired, maps, times_replaced


def problems_of_file(path: str | Path) -> list[Problem]:
    """Every problem of a scenario file: schema, names, grid, and those found by building it."""
    from cosim.build import VALIDATE_CONNECT_S
    from cosim.master import Cosimulation

    path = Path(path)
    try:
        data, source = read_yaml(path)
    except ScenarioError as exc:
        return exc.problems
    if not isinstance(data, dict):
        return [source.problem((), "a scenario is a YAML mapping (name:, stop_time:, ...)")]
    errors: list[dict] = []
    problems: list[Problem] = []
    try:
        Scenario.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        problems = problems_from(exc, source)
    repaired, maps, times_replaced = repair(data, errors)
    try:
        scenario = Scenario.model_validate(repaired)
    except ValidationError:
        return problems  # nothing buildable is left
    remapped = RemappedSource(source, maps)
    duplicates = duplicate_names(scenario, remapped)
    problems += duplicates + ([] if times_replaced else step_grid_problems(scenario, remapped))
    if duplicates:  # build only the first of each name
        seen: set[str] = set()
        dup = {i for i, p in enumerate(scenario.participants) if p.name in seen or seen.add(p.name)}
        repaired, again, _ = repair(repaired, [], {"participants": dup})
        first = remapped.maps  # compose: twice-repaired index -> repaired index -> file index
        maps = {k: [first[k][i] if k in first else i for i in v] for k, v in again.items()}
        scenario, remapped = Scenario.model_validate(repaired), RemappedSource(source, maps)
    if scenario.order is not None:  # checked against every name in the file, broken entries too
        raw = data.get("participants") if isinstance(data.get("participants"), list) else []
        names = [p["name"] for p in raw if isinstance(p, dict) and isinstance(p.get("name"), str)]
        problems += order_problems(scenario, remapped, names)
        scenario = scenario.model_copy(update={"order": None})  # the checks below do not depend on it
    try:
        sim = Cosimulation.from_scenario(scenario, path.parent, remapped,
                                         connect_timeout_s=VALIDATE_CONNECT_S)
    except ScenarioError as exc:
        found = exc.problems
    else:
        found = sim.warnings
        sim.close()
    if times_replaced:  # the placeholders say nothing about when events act
        found = [p for p in found if not (p.field.startswith("events[") and ".time" in p.field)]
    return problems + found


def load_or_explain(path: str | Path) -> tuple[Scenario, SourceMap]:
    """``load_scenario``, but a failure lists every problem of the file, not only the schema's."""
    from cosim.scenario import load_scenario

    try:
        return load_scenario(path)
    except ScenarioError:
        raise ScenarioError(problems_of_file(path)) from None
