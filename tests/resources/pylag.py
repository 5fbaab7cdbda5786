"""The first-order lag of tests/resources/lag/lag.c as a pythonfmu FMI 2.0 co-simulation FMU.

dy/dt = (K u - y) / T, integrated exactly over a step with u held. It is the peer of the
compiled FMU in benchmarks/cosim_overhead.py: same model, a Python doStep.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class PyLagFmu(Fmi2Slave):
    """First-order lag with input u, output y, gain K and time constant T (s)."""

    author = "dem-cosim"
    description = "First-order lag dy/dt = (K u - y) / T, exact over each step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0  # input
        self.y = 0.0  # output
        self.K = 1.0  # static gain
        self.T = 0.1  # s, time constant
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact))
        for name in ("K", "T"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        target = self.K * self.u
        self.y = target + (self.y - target) * math.exp(-step_size / self.T)
        return True
