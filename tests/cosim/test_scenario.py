"""Scenario files: the schema is current, and bad scenarios name file, field, line and fix.

Issue 2, test c: at least eight kinds of bad scenario, each asserting the message names the
field. Kinds checked before building (pydantic) and after (the participants' variables).
"""

from __future__ import annotations

import copy
import re
import shutil
from pathlib import Path

import pytest

from cosim.errors import ScenarioError
from cosim.master import Cosimulation
from cosim.scenario import SCHEMA_PATH, json_schema, load_participant_spec, load_scenario

PYPARTS = Path(__file__).resolve().parent / "pyparts.py"


def test_committed_schema_is_current():
    assert SCHEMA_PATH.read_text(encoding="utf-8") == json_schema(), (
        "scenarios/schema.json is stale: run "
        "python -c 'from cosim.scenario import write_schema; write_schema()'")


def test_example_scenarios_validate(tmp_path):
    for name in ("msd_jacobi", "msd_gauss_seidel"):
        path = SCHEMA_PATH.parent / f"{name}.yaml"
        sim = Cosimulation.from_file(path)
        assert sim.warnings == []
        assert [p.name for p in sim.scenario.participants] == ["mass1", "mass2"]
        sim.close()


def problems_of(path: Path) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        Cosimulation.from_file(path)
    return [str(p) for p in info.value.problems]


def mutate(base: dict, edit) -> dict:
    data = copy.deepcopy(base)
    edit(data)
    return data


BAD = {  # kind -> (edit of the good msd scenario, field and message the one error must name)
    "missing field": (lambda d: d.pop("stop_time"), "stop_time", "required field is missing"),
    "unknown field": (lambda d: d.update(step_sise=0.1), "step_sise",
                      "unknown field; did you mean 'step_size'? remove it"),
    "bad algorithm": (lambda d: d.update(algorithm="newton"), "algorithm",
                      "must be 'jacobi' or 'gauss-seidel'"),
    "negative step": (lambda d: d.update(step_size=-0.1), "step_size", "greater than 0"),
    "stop before start": (lambda d: d.update(start_time=3.0), "(top level)", "must be after start_time"),
    "off-grid stop": (lambda d: d.update(step_size=0.3), "step_size", "not a whole number of steps"),
    "duplicate name": (lambda d: d["participants"][1].update(name="mass1"), "participants[1].name",
                       "already used by participants[0]"),
    "bad kind": (lambda d: d["participants"][0].update(kind="simulink"), "participants[0].kind",
                 "must be 'fmu', 'plc', 'agent' or 'python'"),
    "zenoh without endpoint": (lambda d: d["participants"][0].update(transport={"kind": "zenoh"}),
                               "participants[0].transport", "needs an endpoint"),
    "missing source file": (lambda d: d["participants"][0].update(source="nowhere/mass.fmu"),
                            "participants[0].source", "file not found"),
    "unknown input": (lambda d: d["connections"][0].update(to="mass2.x9"), "connections[0].to",
                      "no input 'x9' on participant 'mass2'"),
    "unknown participant": (lambda d: d["connections"][1].update(**{"from": "mass7.v1"}),
                            "connections[1].from", "no participant 'mass7' (participants: mass1, mass2)"),
    "causality": (lambda d: d["connections"][2].update(**{"from": "mass1.F_c"}), "connections[2].from",
                  "'mass1.F_c' is an input; here it must be output"),
    "input fed twice": (lambda d: d["connections"][1].update(to="mass2.x1"), "connections[1].to",
                        "already fed by connections[0]"),
    "unknown parameter": (lambda d: d["participants"][1]["parameters"].update(kk=1.0),
                          "participants[1].parameters.kk", "no parameter 'kk' on participant 'mass2'"),
    "value type": (lambda d: d.update(events=[{"time": 1.0, "variable": "mass1.F_c", "action": "set",
                                               "value": True}]), "events[0].value", "is Real; True is not"),
    "bias a string": (lambda d: d.update(events=[{"time": 1.0, "variable": "mass1.F_c", "action": "bias",
                                                  "value": "x"}]), "events[0]", "a bias must be a number"),
    "unknown recorded variable": (lambda d: d["recording"]["variables"].append("mass2.a2"),
                                  "recording.variables[5]", "no output 'a2' on participant 'mass2'"),
}


def line_of(problem: str) -> int:
    return int(re.search(r"\(line (\d+)\)", problem).group(1))


@pytest.mark.parametrize("kind", sorted(BAD))
def test_bad_scenario_names_the_field(kind, msd_scenario, write_scenario):
    edit, field, message = BAD[kind]
    path = write_scenario(mutate(msd_scenario(), edit))
    problems = problems_of(path)
    errors = [p for p in problems if ": warning:" not in p]
    if kind == "duplicate name":  # mass2 is gone from the file, so everything naming it dangles
        errors, dangling = errors[:1], errors[1:]
        assert len(dangling) == 3 and all("no participant 'mass2' (participants: mass1)" in p
                                          for p in dangling), dangling
    assert len(errors) == 1, problems
    assert errors[0].startswith(f"{path}: {field} (line "), errors[0]
    assert message in errors[0], errors[0]
    # the line points at the field's key in the file (or, for a missing one, its parent mapping)
    key = field.split(".")[-1].split("[")[0]
    text = path.read_text().splitlines()[line_of(errors[0]) - 1]
    if field.endswith("]"):
        assert text.lstrip().startswith("-"), (text, errors[0])  # the list item itself
    else:
        assert kind in ("missing field", "stop before start") or key in text, (text, errors[0])


def test_unknown_variable_lists_the_names_that_exist(msd_scenario, write_scenario):
    path = write_scenario(mutate(msd_scenario(), lambda d: d["connections"][0].update(to="mass2.x9")))
    (problem,) = problems_of(path)
    assert problem.endswith("no input 'x9' on participant 'mass2' (inputs: x1, v1)")
    path = write_scenario(mutate(msd_scenario(), lambda d: d["connections"][2].update(to="mass1.Fc")))
    (problem,) = problems_of(path)
    assert problem.endswith("no input 'Fc' on participant 'mass1' (inputs: F_c); did you mean 'F_c'?")


def test_causality_message_says_what_is_allowed(msd_scenario, write_scenario):
    path = write_scenario(mutate(msd_scenario(), lambda d: d["connections"][2].update(
        **{"from": "mass1.F_c", "to": "mass2.x1"})))
    problems = problems_of(path)
    assert any("'mass1.F_c' is an input; here it must be output (outputs of 'mass1': x1, v1)" in p
               for p in problems), problems
    assert any("connections[2].to" in p and "already fed by connections[0]" in p for p in problems)


def test_every_problem_is_reported_at_once(msd_scenario, write_scenario):
    def edit(d):
        d["connections"][0]["to"] = "mass2.nope"
        d["connections"][1]["from"] = "ghost.v1"
        d["participants"][0]["parameters"]["m9"] = 1.0
        d["recording"]["variables"] = ["mass1.zz"]

    text = "\n".join(problems_of(write_scenario(mutate(msd_scenario(), edit))))
    for field in ("connections[0].to", "connections[1].from", "participants[0].parameters.m9",
                  "recording.variables[0]"):
        assert field in text, text


def test_pydantic_problems_are_all_reported_with_lines(write_scenario):
    path = write_scenario(
        "name: x\n"
        "step_size: 0\n"
        "algorithm: newton\n"
        "participants:\n"
        "  - {name: a, kind: python}\n")
    text = str(pytest.raises(ScenarioError, load_scenario, path).value)
    assert "stop_time (line 1): required field is missing" in text
    assert "step_size (line 2)" in text and "algorithm (line 3)" in text
    assert "participants[0].source (line 5): required field is missing" in text


def test_not_yaml_names_the_line(write_scenario):
    path = write_scenario("name: x\nparticipants: [\n  - a: b\n")
    (problem,) = pytest.raises(ScenarioError, load_scenario, path).value.problems
    assert problem.field.startswith("line ") and "not valid YAML" in problem.message


def test_algebraic_loop_under_gauss_seidel_is_named(write_scenario):
    data = {
        "name": "loop", "stop_time": 1.0, "step_size": 0.1, "algorithm": "gauss-seidel",
        "participants": [
            {"name": n, "kind": "python", "source": f"{PYPARTS}:double",
             "options": {"inputs": {"u": 0.0}, "outputs": {"y": 0.0}}} for n in ("a", "b")],
        "connections": [{"from": "a.y", "to": "b.u"}, {"from": "b.y", "to": "a.u"}],
    }
    (problem,) = problems_of(write_scenario(data))
    assert "connections[0] (line" in problem
    assert "algebraic loop under gauss-seidel: a.y -> b.u, b.y -> a.u" in problem
    data["algorithm"] = "jacobi"  # a one-step delay on every connection: no loop
    sim = Cosimulation.from_file(write_scenario(data, "jacobi.yaml"))
    sim.close()


def test_warnings_do_not_stop_a_run(msd_scenario, write_scenario):
    def edit(d):
        d["connections"].pop(2)  # mass1.F_c left unconnected: it has a start value, so no warning
        d["events"] = [{"time": 50.0, "variable": "mass1.F_c", "action": "set", "value": 1.0}]

    sim = Cosimulation.from_file(write_scenario(mutate(msd_scenario(), edit)))
    assert [w.field.split(" ")[0] for w in sim.warnings] == ["events[0].time"]
    assert "it would never act" in str(sim.warnings[0])
    sim.close()


def test_two_pythonfmu_scripts_with_one_module_name_are_refused(msd_scenario, write_scenario, tmp_path):
    clone = tmp_path / "other" / "msd_mass1.py"  # same module name, different code
    clone.parent.mkdir()
    shutil.copy(Path(__file__).resolve().parents[2] / "fmu" / "examples" / "msd_mass1.py", clone)
    clone.write_text(clone.read_text() + "\n# a different model\n")

    def edit(d):
        d["participants"][1] = {**d["participants"][0], "name": "twin", "source": str(clone)}
        d["connections"] = []
        d["recording"] = {}

    problems = problems_of(write_scenario(mutate(msd_scenario(), edit)))
    assert any("participants[1].source" in p and "pythonfmu module 'msd_mass1' is also the module of "
               "participant 'mass1'" in p for p in problems), problems

    def alone(d):  # the clone alone, after the original was loaded in this process
        d["participants"] = [{**d["participants"][0], "source": str(clone)}]
        d["connections"], d["recording"] = [], {}

    Cosimulation.from_file(write_scenario(msd_scenario(), "original.yaml")).close()
    (problem,) = problems_of(write_scenario(mutate(msd_scenario(), alone), "alone.yaml"))
    assert "participants[0].source" in problem and "was already loaded in this process" in problem


def test_python_source_errors_name_the_source(write_scenario):
    data = {"name": "py", "stop_time": 1.0, "step_size": 0.5, "participants": [
        {"name": "a", "kind": "python", "source": f"{PYPARTS}:nothing_here"},
        {"name": "b", "kind": "python", "source": f"{PYPARTS}:not_a_participant"},
        {"name": "c", "kind": "python", "source": "no_such_package.mod:f"},
        {"name": "d", "kind": "python", "source": f"{PYPARTS}:exploding_factory", "options": {"port": 102}}]}
    text = "\n".join(problems_of(write_scenario(data)))
    assert "participants[3].source" in text and "raised RuntimeError: cannot open 102" in text
    assert "participants[0].source" in text and "has no attribute 'nothing_here'" in text
    assert "participants[1].source" in text and "returned int, not a Participant" in text
    assert "participants[2].source" in text and "cannot import module 'no_such_package.mod'" in text


def test_participant_spec_file_for_serve(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("name: mass1\nkind: fmu\nsource: m.fmu\n"
                    "transport: {kind: zenoh, endpoint: tcp/127.0.0.1:7447}\n")
    spec = load_participant_spec(path)
    assert (spec.name, spec.transport.endpoint, spec.step_multiple) == ("mass1", "tcp/127.0.0.1:7447", 1)
    path.write_text("name: mass1\nkind: fmu\nsourse: m.fmu\n")
    text = str(pytest.raises(ScenarioError, load_participant_spec, path).value)
    assert "source (line 1): required field is missing" in text
    assert "sourse (line 3): unknown field; did you mean 'source'?" in text


def test_validate_initialises_up_to_t0(write_scenario, capsys):
    from cosim.commands import validate_scenario

    data = {"name": "init", "stop_time": 1.0, "step_size": 0.5, "participants": [
        {"name": "fine", "kind": "python", "source": f"{PYPARTS}:double",
         "options": {"inputs": {"u": 0.0}, "outputs": {"y": 0.0}}},
        {"name": "dead", "kind": "python", "source": f"{PYPARTS}:FailsAtSetup"}]}
    path = write_scenario(data)
    assert validate_scenario(path, initialise=False) == 0
    assert validate_scenario(path) == 1
    out = capsys.readouterr().out
    assert "participants[1] (line 13): initialisation failed: participant 'dead': setup failed at t=0 s: " \
           "the device does not answer" in out


def test_readme_example_is_a_valid_scenario(tmp_path):
    text = (SCHEMA_PATH.parent.parent / "README.md").read_text(encoding="utf-8")
    start = text.index("name: msd_jacobi  ")
    block = text[start:text.index("```", start)]
    examples = SCHEMA_PATH.parent.parent / "fmu" / "examples"
    block = block.replace("../fmu/examples/", f"{examples}/")
    path = tmp_path / "readme.yaml"
    path.write_text(block, encoding="utf-8")
    sim = Cosimulation.from_file(path)
    assert sim.warnings == [] and len(sim.scenario.connections) == 3
    sim.close()


def test_required_input_left_unconnected_is_a_warning(write_scenario):
    data = {"name": "req", "stop_time": 1.0, "step_size": 0.5, "participants": [
        {"name": "plc", "kind": "python", "source": f"{PYPARTS}:NeedsInput"}]}
    sim = Cosimulation.from_file(write_scenario(data))
    (warning,) = sim.warnings
    assert warning.severity == "warning" and warning.field.startswith("participants[0] (line 5)")
    assert "input 'plc.u' is required but is not connected" in warning.message
    sim.close()
    data["participants"][0]["start_values"] = {"u": 2.0}  # given explicitly: no warning
    sim = Cosimulation.from_file(write_scenario(data, "given.yaml"))
    assert sim.warnings == []
    assert sim.run().status == "ok" and sim.value("plc.y") == 2.0


def test_a_pythonfmu_script_that_does_not_build_names_the_source(write_scenario, tmp_path):
    script = tmp_path / "broken_model.py"
    script.write_text("from pythonfmu import Fmi2Slave\n\n\nclass Broken(Fmi2Slave):\n"
                      "    def do_step(self, t, dt)\n")  # no colon
    data = {"name": "broken", "stop_time": 1.0, "step_size": 0.5,
            "participants": [{"name": "b", "kind": "fmu", "source": str(script)}]}
    (problem,) = problems_of(write_scenario(data))
    assert "participants[0].source (line 7)" in problem and "pythonfmu could not build" in problem
    assert "SyntaxError" in problem


def test_connection_types_must_match(gain3_fmu, write_scenario):
    """Boolean -> Real is refused; Integer -> Real is allowed; gain needs numbers."""
    parts = [{"name": n, "kind": "fmu", "source": str(gain3_fmu)} for n in ("g1", "g2")]
    data = {"name": "types", "stop_time": 1.0, "step_size": 0.5, "participants": parts,
            "connections": [{"from": "g1.positive", "to": "g2.u"},
                            {"from": "g2.count", "to": "g1.u"},
                            {"from": "g1.y", "to": "g2.enable", "gain": 2.0}]}
    problems = problems_of(write_scenario(data))
    assert len(problems) == 2, problems
    assert "connections[0] (line" in problems[0]
    assert "type mismatch: 'g1.positive' is Boolean but 'g2.u' is Real" in problems[0]
    assert "connections[2] (line" in problems[1]
    assert "'g1.y' is Real but 'g2.enable' is Boolean" in problems[1]


def test_fmu_without_a_binary_for_this_platform_is_refused_before_t0(lag_fmu_path, write_scenario, tmp_path):
    import zipfile

    stripped = tmp_path / "lag_sources_only.fmu"
    with zipfile.ZipFile(lag_fmu_path) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    data = {"name": "nobin", "stop_time": 1.0, "step_size": 0.5,
            "participants": [{"name": "lag", "kind": "fmu", "source": str(stripped)}]}
    (problem,) = problems_of(write_scenario(data))
    assert "participants[0].source (line" in problem
    assert "lag_sources_only.fmu has no binary for this platform (linux64); it has: c-code" in problem


def test_schema_problems_do_not_hide_the_others(msd_scenario, write_scenario):
    """A broken participant is left out, the rest is built and checked: one report for everything."""
    def edit(d):
        d["algorithm"] = "newton"                      # schema: a setting
        d["participants"][1]["step_multiple"] = 0      # schema: inside a participant
        d["connections"].append({"from": "mass1.x1", "to": "mass1.F_c", "gain": "two"})  # schema
        d["connections"][2]["from"] = "mass1.v9"       # found by building mass1
        d["events"] = [{"time": 1.0, "variable": "mass2.x1", "action": "set", "value": 0.0}]  # on mass2
        d["recording"]["variables"].append("mass1.q")  # found by building mass1

    problems = problems_of(write_scenario(mutate(msd_scenario(), edit)))
    fields = [p.split(": ")[1].split(" (line")[0] for p in problems]
    assert fields == ["algorithm", "participants[1].step_multiple", "connections[3].gain",
                      "connections[2].from", "recording.variables[5]"], problems
    assert "no output 'v9' on participant 'mass1' (outputs: x1, v1)" in problems[3]


def test_loop_finder_names_each_cycle_once():
    from cosim.checks import _cycles

    # a -> b -> c -> a (connections 0, 1, 2), c -> d (3, no cycle), e -> e (4, a self-loop)
    edges = {"a": [("b", 0)], "b": [("c", 1)], "c": [("a", 2), ("d", 3)], "e": [("e", 4)]}
    assert sorted(sorted(c) for c in _cycles(edges)) == [[0, 1, 2], [4]]
    assert _cycles({"a": [("b", 0)], "b": [("c", 1)]}) == []


def test_three_participant_loop_under_gauss_seidel(write_scenario):
    data = {
        "name": "loop3", "stop_time": 1.0, "step_size": 0.1, "algorithm": "gauss-seidel",
        "participants": [
            {"name": n, "kind": "python", "source": f"{PYPARTS}:double",
             "options": {"inputs": {"u": 0.0}, "outputs": {"y": 0.0}}} for n in ("a", "b", "c")],
        "connections": [{"from": "a.y", "to": "b.u"}, {"from": "b.y", "to": "c.u"},
                        {"from": "c.y", "to": "a.u"}],
    }
    (problem,) = problems_of(write_scenario(data))
    assert "algebraic loop under gauss-seidel: a.y -> b.u, b.y -> c.u, c.y -> a.u" in problem
