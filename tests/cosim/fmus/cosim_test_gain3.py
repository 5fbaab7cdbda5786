"""An FMI 3.0 FMU built with pythonfmu3: y = gain * u, z = integral of u, plus Int32 and Boolean variables
(exercises the FMI 3 adapter for every type the master passes)."""

from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability, Int32


class CosimTestGain3(Fmi3Slave):
    """y = gain * u; z integrates u over time (state, so save/load is visible)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0  # s, the independent variable FMI 3 requires
        self.gain = 2.0
        self.u = 0.0
        self.y = 0.0
        self.z = 0.0
        self.enable = True  # input: when false, z stops integrating
        self.count = 0  # output: doStep calls so far
        self.positive = False  # output: u > 0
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

        self.register_variable(Boolean("enable", causality=Fmi3Causality.input,
                                       variability=Fmi3Variability.discrete, start=True))
        self.register_variable(Int32("count", causality=Fmi3Causality.output,
                                     variability=Fmi3Variability.discrete, initial=Fmi3Initial.exact,
                                     start=0))
        self.register_variable(Boolean("positive", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.discrete, initial=Fmi3Initial.exact,
                                       start=False))

    def _get_fmu_state(self):
        # every variable is registered: that is the whole state (so it is built with state handling)
        return super()._get_fmu_state()

    def do_step(self, current_time, step_size, no_set_fmu_state_prior=False):
        if self.enable:
            self.z += self.u * step_size
        self.count += 1
        self.positive = self.u > 0
        self.y = self.gain * self.u
        return True
