"""Mass 1 of the two-mass oscillator, as a pythonfmu FMI 2.0 co-simulation FMU.

    wall --k1,c1-- [m1] --(coupling force F_c from mass 2)

m1 x1'' = -k1 x1 - c1 v1 + F_c, with F_c held constant over a communication step
(zero-order hold); integrated by RK4 with n_sub substeps, so that the coupling error
(first order in the communication step) dominates. SI units: m, s, kg, N.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


def rk4_oscillator(x, v, force, m, k, c, h, n_sub):
    """Advance m x'' = -k x - c v + force by h with n_sub RK4 substeps (force held)."""
    dt = h / n_sub

    def acc(xx, vv):
        return (-k * xx - c * vv + force) / m

    for _ in range(n_sub):
        a1, b1 = v, acc(x, v)
        a2, b2 = v + 0.5 * dt * b1, acc(x + 0.5 * dt * a1, v + 0.5 * dt * b1)
        a3, b3 = v + 0.5 * dt * b2, acc(x + 0.5 * dt * a2, v + 0.5 * dt * b2)
        a4, b4 = v + dt * b3, acc(x + dt * a3, v + dt * b3)
        x, v = x + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4), v + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
    return x, v


class MsdMass1(Fmi2Slave):
    """Mass m1 on a spring-damper to the wall, pushed by the coupling force F_c."""

    author = "dem-cosim"
    description = "Mass 1 of the two-mass oscillator (force input, position/velocity outputs)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m1 = 1.0  # kg
        self.k1 = 10.0  # N/m
        self.c1 = 0.1  # N s/m
        self.n_sub = 10.0  # RK4 substeps per communication step
        self.F_c = 0.0  # N, input
        self.x1 = 1.0  # m, output (start value settable)
        self.v1 = 0.0  # m/s, output (start value settable)
        for name in ("m1", "k1", "c1", "n_sub"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("F_c", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        for name in ("x1", "v1"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact))

    def _get_fmu_state(self):
        # the registered variables (x1, v1, inputs, parameters) are the whole state: so say so,
        # and the FMU is built with get/set/serialize FMU state
        return super()._get_fmu_state()

    def do_step(self, current_time, step_size):
        self.x1, self.v1 = rk4_oscillator(self.x1, self.v1, self.F_c, self.m1, self.k1, self.c1,
                                          step_size, max(1, int(self.n_sub)))
        return True
