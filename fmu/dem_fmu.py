"""FMI 2.0 co-simulation FMU of a DEM scene, over ``dem`` via ``fmu.dem_scenes`` (PSM) and
``fmu.dem_scenes_calibration`` (lifting cylinder, rotating drum).

Build with ``cosim build-fmus`` (``fmu/build/dem.fmu``). It runs inside the host's Python
and imports ``dem`` and ``fmu.*`` from the installed dem-cosim.

- Parameter ``scene`` chooses the scene: ``psm`` (film, parcel, effectors; 4.2),
  ``lifting_cylinder`` (static angle of repose) or ``rotating_drum`` (dynamic angle; 5.4.1);
  the scene is built (or its settled state loaded from the scene's cache) at the end of
  initialisation, not when the FMU is instantiated. The calibration scenes take the Table 5.2
  parameters ``material_cof``, ``material_cor``, ``material_corf``, ``material_cohesion`` and
  report ``aor_static`` / ``aor_dynamic`` with ``calibration_progress`` and ``calibration_valid``.
- Each communication step of h seconds runs ``round(h / dem_dt)`` DEM steps (the remainder
  carried to the next step); ``dem_substeps`` reports them.
  The effector inputs (pose at the start of the step and velocity) move each effector
  kinematically through the step (PSM).
- FMI get/set FMU state carries the scene's checkpoint (particles, bonds, bodies, contact
  history), serialisable, so a reset or a branch costs a copy, not a re-initialisation.
- Bulk particle positions are published on zenoh under ``cosim/<run_id>/<instance>/particles``
  every 1/particles_rate_hz of simulated time (0 = off, the default).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pythonfmu import Fmi2Slave

from fmu.dem_scenes import DEM_VARIABLES, MAX_EFFECTORS, default_values
from fmu.dem_scenes_calibration import calibration_defaults, open_dem_scene, surface_profile
from fmu.fmu_vars import CALIBRATION_VARIABLES, Fmi2Binding, Var
from fmu.particle_stream import ParticlePublisher

DEM_FMU_VARIABLES: tuple[Var, ...] = (*DEM_VARIABLES, *CALIBRATION_VARIABLES)
"""The DEM FMU's table: the PSM's (fmu.dem_scenes) and the calibration scenes' (fmu.fmu_vars)."""
DEM_DESCRIPTION = "DEM digital twin of the PSM (reference 4.2) and the calibration scenes (5.4.1), SI units"
DEM_EXPERIMENT = (0.0, 1.0, 0.02)  # s: start, stop, step


class DemLogic:
    """The DEM FMU without its FMI binding (shared by the FMI 2.0 and 3.0 slaves)."""

    variables: tuple[Var, ...]

    def _init_values(self) -> None:
        for name, value in {**default_values(), **calibration_defaults()}.items():
            setattr(self, name, value)
        for var in self.variables:
            if var.shape:  # FMI 3.0 arrays: numpy, which the FMI 3.0 getter flattens
                setattr(self, var.name, np.zeros(var.shape))
        self._scene: Any = None
        self._publisher: ParticlePublisher | None = None
        self._time = 0.0
        self._surface_edges: np.ndarray | None = None

    def _start(self, start_time: float, instance_name: str) -> None:
        """Build the scene from the parameters; the outputs show the initial (settled) state."""
        params = {v.name: getattr(self, v.name) for v in self.variables if v.causality == "parameter"}
        self._scene = open_dem_scene(params)
        if any(v.name == "surface_z" for v in self.variables):
            self._surface_edges = self._surface_bins(len(self.surface_z))
            self.surface_x = 0.5 * (self._surface_edges[1:] + self._surface_edges[:-1])
        self._time = start_time
        self._publisher = ParticlePublisher(self.run_id, instance_name, self.zenoh_endpoint,
                                            float(self.particles_rate_hz))
        self._publisher.next_t = start_time
        self._update_outputs()  # the effectors stay at the scene's start pose until the first step
        self._publisher.maybe_publish(self._time, self._scene.particle_positions)

    def _surface_bins(self, n: int) -> np.ndarray:
        """Bin edges along x (m): the scene's range, else the extent of its particles at the start."""
        span = getattr(self._scene, "surface_range_m", None)
        if span is None:
            x = np.asarray(self._scene.particle_positions())[:, 0]
            span = (float(np.min(x)), float(np.max(x)) + 1e-9)
        return np.linspace(span[0], span[1], n + 1)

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
        if self._surface_edges is not None:
            self.surface_z = surface_profile(self._scene.particle_positions(), self._surface_edges)

    def _logic_state(self) -> dict[str, Any]:
        outputs = {v.name: getattr(self, v.name) for v in self.variables if v.causality != "parameter"}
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


class DemFmu(DemLogic, Fmi2Binding, Fmi2Slave):
    """A DEM digital twin (PSM, lifting cylinder, rotating drum) as an FMI 2.0 co-simulation slave."""

    variables = DEM_FMU_VARIABLES
    script = "dem_fmu.py"
    fmu_description = DEM_DESCRIPTION
    fmu_experiment = DEM_EXPERIMENT
