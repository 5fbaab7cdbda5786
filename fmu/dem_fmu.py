"""FMI 2.0 co-simulation FMU of a DEM scene (``psm`` first), over ``dem`` via ``fmu.dem_scenes``.

Build with ``cosim build-fmus`` (``fmu/build/dem.fmu``). It runs inside the host's Python
and imports ``dem`` and ``fmu.dem_scenes`` from the installed dem-cosim.

- Parameter ``scene`` chooses the scene; the scene is built (or its settled state loaded
  from the scene's cache) at the end of initialisation, not when the FMU is instantiated.
- Each communication step of h seconds runs ``ceil(h / dem_dt)`` DEM sub-steps of h / n.
  The effector inputs (pose at the start of the step and velocity) move each effector
  kinematically through the step.
- FMI get/set FMU state carries the scene's checkpoint (particles, bonds, bodies, contact
  history), serialisable, so a reset or a branch costs a copy, not a re-initialisation.
- Bulk particle positions are published on zenoh under ``cosim/<run_id>/<instance>/particles``
  every 1/particles_rate_hz of simulated time (0 = off, the default).
"""

from __future__ import annotations

import math
import pickle
from typing import Any

from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment

from fmu.dem_scenes import DEM_VARIABLES, MAX_EFFECTORS, default_values, open_scene
from fmu.fmu_vars import check_description, register_fmi2
from fmu.particle_stream import ParticlePublisher


class DemLogic:
    """The DEM FMU without its FMI binding."""

    def _init_values(self) -> None:
        for name, value in default_values().items():
            setattr(self, name, value)
        self._scene: Any = None
        self._publisher: ParticlePublisher | None = None
        self._time = 0.0

    def _start(self, start_time: float, instance_name: str) -> None:
        """Build the scene from the parameters; the outputs show the initial (settled) state."""
        params = {v.name: getattr(self, v.name) for v in DEM_VARIABLES if v.causality == "parameter"}
        self._scene = open_scene(params)
        self._time = start_time
        self._publisher = ParticlePublisher(self.run_id, instance_name, self.zenoh_endpoint,
                                            float(self.particles_rate_hz))
        self._publisher.next_t = start_time
        self._update_outputs()  # the effectors stay at the scene's start pose until the first step
        self._publisher.maybe_publish(self._time, self._scene.particle_positions)

    def _substeps(self, h: float) -> int:
        dt = self._scene.dt_s
        return max(1, math.ceil(h / dt - 1e-9))

    def _apply_effectors(self) -> None:
        for i in range(1, min(int(self.n_effectors), MAX_EFFECTORS) + 1):
            pos = tuple(getattr(self, f"effector{i}_{c}") for c in ("x", "y", "z"))
            vel = tuple(getattr(self, f"effector{i}_v{c}") for c in ("x", "y", "z"))
            self._scene.set_effector(i, pos, vel, getattr(self, f"effector{i}_tilt"),
                                     getattr(self, f"effector{i}_omega"))

    def _advance(self, t: float, h: float) -> None:
        self._apply_effectors()
        self.dem_substeps = self._scene.advance(h, self._substeps(h))
        self._time = t + h
        self._update_outputs()
        self._publisher.maybe_publish(self._time, self._scene.particle_positions)

    def _update_outputs(self) -> None:
        for name, value in self._scene.outputs().items():
            setattr(self, name, value)
        self.n_particles = int(self._scene.n_particles)

    def _logic_state(self) -> dict[str, Any]:
        outputs = {v.name: getattr(self, v.name) for v in DEM_VARIABLES if v.causality != "parameter"}
        return {"scene": self._scene.save_state(), "values": outputs, "time": self._time,
                "next_publish_t": self._publisher.next_t}

    def _restore_logic_state(self, state: dict[str, Any]) -> None:
        self._scene.load_state(state["scene"])
        for name, value in state["values"].items():
            setattr(self, name, value)
        self._time = state["time"]
        self._publisher.next_t = state["next_publish_t"]

    def _close(self) -> None:
        if self._publisher is not None:
            self._publisher.close()


class DemFmu(DemLogic, Fmi2Slave):
    """A DEM digital twin (PSM: film, parcel, effectors) as an FMI 2.0 co-simulation slave."""

    author = "dem-cosim"
    description = "DEM digital twin of the PSM (reference 4.2) and calibration scenes, SI units"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.02)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._init_values()
        self._start_time = 0.0
        register_fmi2(self, DEM_VARIABLES)
        check_description(self, "dem_fmu.py")

    def setup_experiment(self, start_time: float, *args: Any) -> None:
        self._start_time = start_time

    def exit_initialization_mode(self) -> None:
        self._start(self._start_time, self.instance_name)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._advance(current_time, step_size)
        return True

    def terminate(self) -> None:
        self._close()

    def _get_fmu_state(self) -> dict[str, Any]:
        return self._logic_state()

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._restore_logic_state(state)

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)
