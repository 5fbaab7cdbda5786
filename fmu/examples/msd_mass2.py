"""Mass 2 and the coupling spring-damper of the two-mass oscillator, as a pythonfmu FMU.

    (x1, v1 of mass 1) --kc,cc-- [m2] --k2,c2-- wall

m2 x2'' = -k2 x2 - c2 v2 - F_c with F_c = kc (x2 - x1) + cc (v2 - v1), the force the
coupling puts on mass 1 (an output). x1 and v1 are held over a communication step; RK4
with n_sub substeps inside. SI units: m, s, kg, N.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class MsdMass2(Fmi2Slave):
    """Mass m2 tied to the wall and, through the coupling, to mass 1."""

    author = "dem-cosim"
    description = "Mass 2 and coupling of the two-mass oscillator (position inputs, force output)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m2 = 1.0  # kg
        self.k2 = 10.0  # N/m
        self.c2 = 0.1  # N s/m
        self.kc = 20.0  # N/m, coupling spring
        self.cc = 0.2  # N s/m, coupling damper
        self.n_sub = 10.0  # RK4 substeps per communication step
        self.x1 = 0.0  # m, input
        self.v1 = 0.0  # m/s, input
        self.x2 = 0.0  # m, output (start value settable)
        self.v2 = 0.0  # m/s, output (start value settable)
        self.F_c = 0.0  # N, output: force on mass 1
        for name in ("m2", "k2", "c2", "kc", "cc", "n_sub"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        for name in ("x1", "v1"):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
        for name in ("x2", "v2", "F_c"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact))

    def _force(self, x2, v2):
        return self.kc * (x2 - self.x1) + self.cc * (v2 - self.v1)

    def _acc(self, x2, v2):
        return (-self.k2 * x2 - self.c2 * v2 - self._force(x2, v2)) / self.m2

    def exit_initialization_mode(self):
        self.F_c = self._force(self.x2, self.v2)

    def _get_fmu_state(self):
        # the registered variables (x2, v2, F_c, inputs, parameters) are the whole state: so say so,
        # and the FMU is built with get/set/serialize FMU state
        return super()._get_fmu_state()

    def do_step(self, current_time, step_size):
        n = max(1, int(self.n_sub))
        dt = step_size / n
        x, v = self.x2, self.v2
        for _ in range(n):
            a1, b1 = v, self._acc(x, v)
            a2, b2 = v + 0.5 * dt * b1, self._acc(x + 0.5 * dt * a1, v + 0.5 * dt * b1)
            a3, b3 = v + 0.5 * dt * b2, self._acc(x + 0.5 * dt * a2, v + 0.5 * dt * b2)
            a4, b4 = v + dt * b3, self._acc(x + dt * a3, v + dt * b3)
            x, v = x + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4), v + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        self.x2, self.v2 = x, v
        self.F_c = self._force(x, v)
        return True
