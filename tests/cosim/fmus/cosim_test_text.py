"""A pythonfmu FMU with String variables (exercises the adapters' String path)."""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, String


class CosimTestText(Fmi2Slave):
    """greeting = "hello " + who; n counts the steps."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.who = "nobody"
        self.greeting = ""
        self.n = 0
        self.register_variable(String("who", causality=Fmi2Causality.input,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(String("greeting", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))
        self.register_variable(Integer("n", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        self.greeting = f"hello {self.who}"
        self.n += 1
        return True
