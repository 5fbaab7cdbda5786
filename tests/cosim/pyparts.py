"""Plain Python participants for the tests (loaded by path: `.../pyparts.py:name`)."""

from __future__ import annotations

from cosim.errors import ParticipantError
from cosim.participant import Participant, Variable


def double(t, inputs):
    """y = 2 u (direct feedthrough)."""
    return {"y": 2.0 * inputs["u"]}


def clock(t, inputs):
    """Outputs the time at the end of the step and how often it was called."""
    return {"t": t, "calls": inputs.get("calls_in", 0) + 1}


def not_a_participant():
    """A factory that returns no Participant: used to test bad sources."""
    return 42


class FailsAtSetup(Participant):
    """A participant whose initialisation fails (tests of `cosim validate` up to t=0)."""

    def __init__(self, name: str = "bad"):
        self.name = name

    def variables(self) -> list[Variable]:
        return [Variable("y", "output", start=0.0)]

    def setup(self, start_time, parameters):
        raise ParticipantError(self.name, "setup", "the device does not answer", start_time)

    def set_inputs(self, values):
        pass

    def step(self, t, dt):
        pass

    def get_outputs(self):
        return {"y": 0.0}


def echo_seed(t, inputs):
    """y = the seed parameter it was given."""
    return {"y": inputs["seed"]}


class NeedsInput(Participant):
    """A participant with a required input (a PLC tag it cannot run without, say)."""

    def __init__(self, name: str = "needs"):
        self.name = name
        self.u = 0.0

    def variables(self) -> list[Variable]:
        return [Variable("u", "input", start=0.0, required=True), Variable("y", "output", start=0.0)]

    def setup(self, start_time, parameters):
        self.u = parameters.get("u", 0.0)

    def set_inputs(self, values):
        self.u = values.get("u", self.u)

    def step(self, t, dt):
        pass

    def get_outputs(self):
        return {"y": self.u}


def exploding_factory(**options):
    """A factory whose own code fails."""
    raise RuntimeError(f"cannot open {options.get('port', 'the port')}")


def ramp3(t, inputs):
    """a = [t, 2 t, 3 t] (an array output)."""
    return {"a": [t, 2.0 * t, 3.0 * t]}


def echo_array(t, inputs):
    """y = the array input u, as it was used in the step."""
    return {"y": list(inputs["u"])}
