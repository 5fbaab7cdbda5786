"""A pythonfmu FMU built with get/set FMU state but without serialization (tests state tokens)."""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class CosimTestHandles(Fmi2Slave):
    """x integrates 1: x = t."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact))

    def _get_fmu_state(self):
        # x is the whole state
        return super()._get_fmu_state()

    def do_step(self, current_time, step_size):
        self.x += step_size
        return True
