"""FMI 3.0 variant of the actuator FMU (pythonfmu3): the same variables and logic as
``fmu/actuator_fmu.py``, which it imports from the installed dem-cosim.

Build with ``cosim build-fmus`` (``fmu/build/actuator3.fmu``).
"""

from __future__ import annotations

import pickle
from typing import Any

from pythonfmu3 import Fmi3Slave
from pythonfmu3.default_experiment import DefaultExperiment

from fmu.actuator_fmu import ACTUATOR_VARIABLES, ActuatorLogic
from fmu.fmu_vars import Var, check_description, register_fmi3

# FMI 3.0 requires the independent variable ``time`` as the first variable.
_TIME = Var("time", "independent", "Real", "s", "simulation time")


class ActuatorFmu3(ActuatorLogic, Fmi3Slave):
    """One PSM actuator-unit (slide, tilt, lift) as an FMI 3.0 co-simulation slave."""

    author = "dem-cosim"
    description = "PSM actuator-unit kinematics (reference 4.4.1, Table 4.1), SI units, FMI 3.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.02)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.time = 0.0
        self._init_values()
        register_fmi3(self, (_TIME, *ACTUATOR_VARIABLES))
        check_description(self, "actuator_fmu3.py")

    def exit_initialization_mode(self) -> None:
        self._start()

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._advance(current_time, step_size)
        self.time = current_time + step_size
        return True

    def _get_fmu_state(self) -> dict[str, Any]:
        return {"time": self.time, **self._logic_state()}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.time = state["time"]
        self._restore_logic_state(state)

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)
