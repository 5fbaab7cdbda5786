from cosim.errors import ParticipantError, Problem, ScenarioError


def test_scenario_error_lists_every_problem():
    problems = [
        Problem("s.yaml", "connections[0].to", "no input 'x' on participant 'a' (inputs: y)"),
        Problem("s.yaml", "participants[1].source", "file not found: m.fmu"),
        Problem("s.yaml", "connections[2].to", "input 'z' is not connected", severity="warning"),
    ]
    err = ScenarioError(problems)
    text = str(err)
    assert text.startswith("2 problem(s)")
    assert "connections[0].to" in text and "participants[1].source" in text
    assert "warning: input 'z'" in text


def test_participant_error_names_participant_call_and_time():
    err = ParticipantError("dem", "fmi2DoStep", "status fatal", time=1.25)
    assert str(err) == "participant 'dem': fmi2DoStep failed at t=1.25 s: status fatal"
