"""A first-order lag written as a plain Participant, for the transport tests.

dy/dt = (K u - y) / T, integrated exactly over a step with u held (as the compiled
lag FMU in tests/resources/lag/ does), plus knobs the tests need: ``fail_at_s`` makes
a step raise, ``die_at_s`` makes the serving process kill itself (SIGKILL) mid-run,
``sleep_at_s`` makes a step hang for ``sleep_s``.
"""

from __future__ import annotations

import math
import os
import pickle
import signal
import time
from collections.abc import Mapping

from cosim.errors import ParticipantError
from cosim.participant import Participant, Value, Variable


class PyLag(Participant):
    """First-order lag; see the module docstring."""

    def __init__(self, name: str = "lag", K: float = 1.0, T: float = 0.1, **knobs: float):
        self.name = name
        self.K, self.T = K, T
        self.knobs = {"fail_at_s": -1.0, "die_at_s": -1.0, "sleep_at_s": -1.0, "sleep_s": 0.0, **knobs}
        self.u = 0.0
        self.y = 0.0
        self.n_steps = 0
        self.terminated = False

    def variables(self) -> list[Variable]:
        return [
            Variable("u", "input", start=0.0),
            Variable("y", "output", start=0.0),
            Variable("n_steps", "output", "Integer", start=0),
            Variable("K", "parameter", start=self.K),
            Variable("T", "parameter", unit="s", start=self.T),
            Variable("y0", "parameter", start=0.0),
        ]

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        self.K = float(parameters.get("K", self.K))
        self.T = float(parameters.get("T", self.T))
        self.y = float(parameters.get("y0", 0.0))
        self.u = float(parameters.get("u", 0.0))
        self.n_steps = 0

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        if "u" in values:
            self.u = float(values["u"])

    def step(self, t: float, dt: float) -> None:
        k = self.knobs
        if 0 <= k["die_at_s"] <= t:
            os.kill(os.getpid(), signal.SIGKILL)
        if 0 <= k["fail_at_s"] <= t:
            raise ParticipantError(self.name, "step", "failed on purpose (t >= fail_at_s)", t)
        if 0 <= k["sleep_at_s"] <= t:
            time.sleep(k["sleep_s"])
        target = self.K * self.u
        self.y = target + (self.y - target) * math.exp(-dt / self.T)
        self.n_steps += 1

    def get_outputs(self) -> dict[str, Value]:
        return {"y": self.y, "n_steps": self.n_steps}

    @property
    def can_save_state(self) -> bool:
        return True

    def save_state(self) -> bytes:
        return pickle.dumps((self.u, self.y, self.n_steps))

    def load_state(self, state: bytes) -> None:
        self.u, self.y, self.n_steps = pickle.loads(state)

    def terminate(self) -> None:
        self.terminated = True


def make_lag(**options: float) -> PyLag:
    """Factory for a `kind: python` participant YAML (options become keywords)."""
    name = str(options.pop("name", "lag"))
    return PyLag(name, **options)
