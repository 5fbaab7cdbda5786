"""Checks that need the participants' variables: run by `cosim validate` and `cosim run` before t=0.

Every check appends ``Problem``s; nothing raises until all are collected (STYLE.md rule 7).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping

from cosim.errors import Problem
from cosim.participant import Participant, Variable
from cosim.scenario import Scenario, SourceMap

_ACCEPTS = {  # variable type -> Python types a value for it may have
    "Real": (int, float), "Integer": (int,), "Boolean": (bool,), "String": (str,),
}
_NUMERIC = ("Real", "Integer")


def _misfit(name: str, var: Variable, value: object) -> str:
    """Why ``value`` cannot be set on ``name``, and the fix."""
    if not var.shape:
        return f"'{name}' is {var.type}; {value!r} is not"
    given = f"{len(value)} values" if isinstance(value, list) else repr(value)
    return (f"'{name}' is an array of {var.size} {var.type} (shape {list(var.shape)}); {given} is not: "
            f"set it with a list of {var.size}")


def value_fits(var: Variable, value: object) -> bool:
    """Whether a scenario value can be given to a variable of this type (no bool for numbers);
    an array variable takes a list of exactly its size."""
    if var.shape:
        return isinstance(value, list) and len(value) == var.size and all(
            value_fits(Variable(var.name, var.causality, var.type), v) for v in value)
    if isinstance(value, bool) and var.type != "Boolean":
        return False
    return isinstance(value, _ACCEPTS[var.type])


def _names(variables: Mapping[str, Variable], causality: str) -> str:
    found = [n for n, v in variables.items() if v.causality == causality]
    return ", ".join(found) if found else "none"


class _Checker:
    def __init__(self, scenario: Scenario, participants: Mapping[str, Participant], source: SourceMap):
        self.scenario = scenario
        self.source = source
        self.problems: list[Problem] = []
        self.vars = {name: {v.name: v for v in p.variables()} for name, p in participants.items()}
        self.participants = participants

    def add(self, path: tuple, message: str, severity: str = "error") -> None:
        self.problems.append(self.source.problem(path, message, severity))

    def lookup(self, path: tuple, full: str, causality: tuple[str, ...] | None = None) -> Variable | None:
        """Resolve `p.var` or add a problem naming what exists."""
        pname, _, vname = full.partition(".")
        if pname not in self.vars:
            self.add(path, f"no participant '{pname}' (participants: {', '.join(self.vars) or 'none'})")
            return None
        var = self.vars[pname].get(vname)
        if var is None:
            want = causality[0] if causality else "output"
            close = difflib.get_close_matches(vname, [n for n, v in self.vars[pname].items()
                                                      if v.causality in (causality or (want,))], n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            self.add(path, f"no {want} '{vname}' on participant '{pname}' "
                           f"({want}s: {_names(self.vars[pname], want)}){hint}")
            return None
        if causality and var.causality not in causality:
            self.add(path, f"'{full}' is {'an' if var.causality[0] in 'aeiou' else 'a'} {var.causality}; "
                           f"here it must be {' or '.join(causality)} "
                           f"({causality[0]}s of '{pname}': {_names(self.vars[pname], causality[0])})")
            return None
        return var

    def connections(self) -> set[str]:
        fed: dict[str, int] = {}
        for i, conn in enumerate(self.scenario.connections):
            src = self.lookup(("connections", i, "from"), conn.from_, ("output",))
            dst = self.lookup(("connections", i, "to"), conn.to, ("input",))
            if dst is not None and conn.to in fed:
                self.add(("connections", i, "to"), f"input '{conn.to}' is already fed by connections"
                         f"[{fed[conn.to]}]; an input takes one connection")
            fed.setdefault(conn.to, i)
            if src is None or dst is None:
                continue
            scaled = conn.gain != 1.0 or conn.offset != 0.0
            if src.shape or dst.shape:
                self._array_connection(i, conn.from_, src, conn.to, dst, scaled)
            elif src.type != dst.type and not (src.type == "Integer" and dst.type == "Real"):
                self.add(("connections", i), f"type mismatch: '{conn.from_}' is {src.type} but "
                         f"'{conn.to}' is {dst.type}; connect variables of the same type")
            elif scaled and (src.type not in _NUMERIC or dst.type != "Real"):
                self.add(("connections", i, "gain"), f"gain/offset need a Real target and a numeric source "
                         f"('{conn.from_}' is {src.type}, '{conn.to}' is {dst.type}); remove them")
        return set(fed)

    def _array_connection(self, i: int, src_name: str, src: Variable, dst_name: str, dst: Variable,
                          scaled: bool) -> None:
        """An array connects only to an array of the same size and type; a gain and offset act on
        each value."""
        def what(var: Variable) -> str:
            return f"an array of {var.size} {var.type} (shape {list(var.shape)})" if var.shape else \
                f"a scalar {var.type}"

        if not (src.shape and dst.shape):
            self.add(("connections", i), f"'{src_name}' is {what(src)} but '{dst_name}' is {what(dst)}; "
                     "an array connects only to an array input of the same size")
        elif src.size != dst.size:
            self.add(("connections", i), f"size mismatch: '{src_name}' is {what(src)} but '{dst_name}' is "
                     f"{what(dst)}; connect arrays of the same size")
        elif src.type != dst.type and not (src.type == "Integer" and dst.type == "Real"):
            self.add(("connections", i), f"type mismatch: '{src_name}' is {what(src)} but '{dst_name}' "
                     f"is {what(dst)}; connect arrays of the same type")
        elif scaled and (src.type not in _NUMERIC or dst.type != "Real"):
            self.add(("connections", i, "gain"), f"gain/offset need a Real target and a numeric source "
                     f"('{src_name}' is {what(src)}, '{dst_name}' is {what(dst)}); remove them")

    def start_values(self) -> set[str]:
        given = set()
        for i, spec in enumerate(self.scenario.participants):
            variables = self.vars.get(spec.name, {})
            for field, allowed in (("parameters", ("parameter",)), ("start_values", ("input", "output"))):
                for vname, value in getattr(spec, field).items():
                    var = variables.get(vname)
                    if var is None or var.causality not in allowed:
                        close = difflib.get_close_matches(
                            vname, [n for n, v in variables.items() if v.causality in allowed], n=1)
                        hint = f"; did you mean '{close[0]}'?" if close else ""
                        self.add(("participants", i, field, vname),
                                 f"no {allowed[0]} '{vname}' on participant '{spec.name}' "
                                 f"({allowed[0]}s: {_names(variables, allowed[0])}){hint}")
                    elif not value_fits(var, value):
                        what = f"an array of {var.size} {var.type}" if var.shape else var.type
                        listed = var.shape and isinstance(value, list)
                        shown = f"{len(value)} values" if listed else repr(value)
                        self.add(("participants", i, field, vname),
                                 f"'{spec.name}.{vname}' is {what}; {shown} is not")
                    else:
                        given.add(f"{spec.name}.{vname}")
        return given

    def events(self) -> None:
        for i, event in enumerate(self.scenario.events):
            var = self.lookup(("events", i, "variable"), event.variable, ("input", "output", "parameter"))
            if var is None:
                continue
            if event.action == "set" and not value_fits(var, event.value):
                self.add(("events", i, "value"), _misfit(event.variable, var, event.value))
            if event.action == "bias" and var.type not in _NUMERIC:
                self.add(("events", i, "action"), f"cannot bias '{event.variable}' of type {var.type}; "
                                                  "use set")
            if not (self.scenario.start_time <= event.time <= self.scenario.stop_time):
                self.add(("events", i, "time"), f"time {event.time} s is outside the run "
                         f"[{self.scenario.start_time}, {self.scenario.stop_time}] s; it would never act",
                         "warning")

    def recording(self) -> None:
        for i, full in enumerate(self.scenario.recording.variables):
            self.lookup(("recording", "variables", i), full, ("output", "input", "parameter"))

    def unconnected(self, fed: set[str], given: set[str]) -> None:
        for i, spec in enumerate(self.scenario.participants):
            for var in self.vars.get(spec.name, {}).values():
                full = f"{spec.name}.{var.name}"
                if var.causality != "input" or full in fed or full in given:
                    continue
                if var.required or var.start is None:
                    why = "is required" if var.required else "has no start value"
                    self.add(("participants", i), f"input '{full}' {why} but is not connected; connect "
                             f"it, or give it start_values: {{{var.name}: ...}}", "warning")

    def loops(self) -> None:
        if self.scenario.algorithm != "gauss-seidel":
            return
        through = {n for n, p in self.participants.items() if getattr(p, "direct_feedthrough", False)}
        edges: dict[str, list[tuple[str, int]]] = {}
        for i, conn in enumerate(self.scenario.connections):
            src, dst = conn.from_.split(".")[0], conn.to.split(".")[0]
            if src in through and dst in through:
                edges.setdefault(src, []).append((dst, i))
        for cycle in _cycles(edges):
            wires = ", ".join(f"{self.scenario.connections[i].from_} -> {self.scenario.connections[i].to}"
                              for i in cycle)
            self.add(("connections", cycle[0]), f"algebraic loop under gauss-seidel: {wires}; every "
                     "participant in it passes inputs straight to outputs; use algorithm: jacobi or "
                     "break the loop with a participant that has state")


def _cycles(edges: dict[str, list[tuple[str, int]]]) -> list[list[int]]:
    """One cycle (as connection indices) per strongly connected part of the graph, found by DFS."""
    found, done = [], set()
    for start in sorted(edges):
        if start in done:
            continue
        stack = [(start, iter(edges.get(start, [])))]
        path_nodes, path_edges = [start], []
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                stack.pop()
                done.add(path_nodes.pop())
                if path_edges:
                    path_edges.pop()
                continue
            dst, idx = nxt
            if dst in path_nodes:
                cut = path_nodes.index(dst)
                found.append(path_edges[cut:] + [idx])
                done.update(path_nodes)
                stack.clear()
                break
            if dst not in done:
                stack.append((dst, iter(edges.get(dst, []))))
                path_nodes.append(dst)
                path_edges.append(idx)
    return found


def check(scenario: Scenario, participants: Mapping[str, Participant], source: SourceMap) -> list[Problem]:
    """Every problem of a built scenario (errors and warnings), in file order of the checks."""
    checker = _Checker(scenario, participants, source)
    fed = checker.connections()
    given = checker.start_values()
    checker.events()
    checker.recording()
    checker.unconnected(fed, given)
    checker.loops()
    return checker.problems
