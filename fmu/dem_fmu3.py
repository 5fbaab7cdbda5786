"""FMI 3.0 variant of the DEM FMU (pythonfmu3): the variables and logic of ``fmu/dem_fmu.py``.

Build with ``cosim build-fmus`` (``fmu/build/dem3.fmu``). Particle positions stay on zenoh
here too: an FMI 3.0 array output needs its size fixed before initialisation, and the
particle count is only known once the scene (or its cached film) is loaded.
"""

from __future__ import annotations

import pickle
from typing import Any

from pythonfmu3 import Fmi3Slave
from pythonfmu3.default_experiment import DefaultExperiment

from fmu.dem_fmu import DemLogic
from fmu.dem_scenes import DEM_VARIABLES
from fmu.fmu_vars import Var, check_description, register_fmi3

_TIME = Var("time", "independent", "Real", "s", "simulation time")


class DemFmu3(DemLogic, Fmi3Slave):
    """A DEM digital twin (PSM: film, parcel, effectors) as an FMI 3.0 co-simulation slave."""

    author = "dem-cosim"
    description = "DEM digital twin of the PSM (reference 4.2), SI units, FMI 3.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.02)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.time = 0.0
        self._init_values()
        register_fmi3(self, (_TIME, *DEM_VARIABLES))
        check_description(self, "dem_fmu3.py")

    def setup_experiment(self, start_time: float, *args: Any) -> None:
        self.time = start_time

    def exit_initialization_mode(self) -> None:
        self._start(self.time, self.instance_name)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._advance(current_time, step_size)
        self.time = current_time + step_size
        return True

    def terminate(self) -> None:
        self._close()

    def _get_fmu_state(self) -> dict[str, Any]:
        return {"fmi3_time": self.time, **self._logic_state()}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self.time = state["fmi3_time"]
        self._restore_logic_state(state)

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)
