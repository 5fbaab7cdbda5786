"""An FMI 3.0 FMU built with pythonfmu3: y = gain * u + integral of u (exercises the FMI 3 adapter)."""

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability


class CosimTestGain3(Fmi3Slave):
    """y = gain * u; z integrates u over time (state, so save/load is visible)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0  # s, the independent variable FMI 3 requires
        self.gain = 2.0
        self.u = 0.0
        self.y = 0.0
        self.z = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("gain", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.tunable, start=2.0))
        self.register_variable(Float64("u", causality=Fmi3Causality.input,
                                       variability=Fmi3Variability.continuous, start=0.0))
        self.register_variable(Float64("y", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.continuous, initial=Fmi3Initial.exact,
                                       start=0.0))
        self.register_variable(Float64("z", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.continuous, initial=Fmi3Initial.exact,
                                       start=0.0))

    def do_step(self, current_time, step_size, no_set_fmu_state_prior=False):
        self.z += self.u * step_size
        self.y = self.gain * self.u
        return True
