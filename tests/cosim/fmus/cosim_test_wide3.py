"""An FMI 3.0 FMU built with pythonfmu3 whose integers need 64 bits: the FMI 3 adapter must get and
set each FMI type through its own call (fmi3GetInt64, fmi3GetUInt64), not through Int32."""

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability, Int64, UInt64


class CosimTestWide3(Fmi3Slave):
    """wide_out = 2 * wide_in (Int64); counter_out = counter_in + 1 (UInt64)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0  # s
        self.wide_in = 0
        self.wide_out = 0
        self.counter_in = 0
        self.counter_out = 0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Int64("wide_in", causality=Fmi3Causality.input,
                                     variability=Fmi3Variability.discrete, start=0))
        self.register_variable(Int64("wide_out", causality=Fmi3Causality.output,
                                     variability=Fmi3Variability.discrete, initial=Fmi3Initial.exact,
                                     start=0))
        self.register_variable(UInt64("counter_in", causality=Fmi3Causality.input,
                                      variability=Fmi3Variability.discrete, start=0))
        self.register_variable(UInt64("counter_out", causality=Fmi3Causality.output,
                                      variability=Fmi3Variability.discrete, initial=Fmi3Initial.exact,
                                      start=0))

    def do_step(self, current_time, step_size, no_set_fmu_state_prior=False):
        self.wide_out = 2 * self.wide_in
        self.counter_out = self.counter_in + 1
        self.time = current_time + step_size
        return True
