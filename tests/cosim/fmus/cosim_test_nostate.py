"""A pythonfmu FMU with hidden state (a step counter it does not register): built without state handling."""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class CosimTestNoState(Fmi2Slave):
    """y = number of steps so far; the count lives in an unregistered attribute."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._count = 0
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        self._count += 1
        self.y = float(self._count)
        return True
