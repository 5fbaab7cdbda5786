"""The soft-PLC's PSM program driving one actuator FMU, in virtual-time lock-step with the master.

    plc (PSM program, S7 or OPC UA, clock: virtual) --unit1.<axis>_cmd--> actuator (FMU setpoints)
    actuator.s_slide --> plc.camera_x (the camera input: the loop closes through the PLC)

The smallest co-simulation with a PLC in it: the PLC lock-step tests and
``benchmarks/plc_roundtrip.py`` both build it here, so that what is measured is what is
tested. ``PlcActuatorLoop(...).scenario(name)`` gives the validated scenario,
``.cosimulation(name)`` the master ready to ``reset()``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.scenario import Scenario

if TYPE_CHECKING:  # the master builds FMUs: imported only when a loop is built
    from cosim.master import Cosimulation

REPO = Path(__file__).resolve().parents[1]
PSM_PROGRAM = REPO / "plc_emulator" / "programs" / "psm.yaml"
ACTUATOR_SCRIPT = REPO / "fmu" / "actuator_fmu.py"
_ACTUATOR_INPUT = {"slide": "set_slide", "tilt": "set_tilt", "lift": "set_stroke"}  # PLC axis -> FMU input


@dataclass
class PlcActuatorLoop:
    """Settings of the loop; the defaults are those of the PLC lock-step tests."""

    protocol: str = "s7"
    """How the participant reaches the PLC: s7 or opcua."""
    plc: dict[str, Any] = field(default_factory=lambda: {"emulator": True})
    """Where the PLC runs: {emulator: true} (started by the participant), or {address: HOST:PORT}
    of a running soft-PLC (with restart: cold to start each run from its initial memory)."""
    stop_time_s: float = 1.5
    step_size_s: float = 0.005
    setpoint_m: float = 0.8
    """Slide setpoint of unit 1 (m); the actuator starts at 0.5 m."""
    axes: tuple[str, ...] = ("slide", "lift")
    """PLC commands of unit 1 wired to the actuator's setpoints (slide, tilt, lift)."""
    extra_outputs: dict[str, str] = field(default_factory=dict)
    """More PLC tags as participant outputs, e.g. {camera_seen: parcel_x}."""
    record: list[str] = field(default_factory=lambda: ["plc.slide_cmd", "actuator.s_slide"])
    record_every: int = 1
    program: Path = PSM_PROGRAM
    actuator: Path = ACTUATOR_SCRIPT

    def scenario(self, name: str) -> Scenario:
        """The co-simulation scenario of this loop (validated like a file)."""
        unknown = sorted(set(self.axes) - set(_ACTUATOR_INPUT))
        if unknown:
            raise ValueError(f"axes {unknown} unknown; choose from {', '.join(_ACTUATOR_INPUT)}")
        outputs = {f"{axis}_cmd": f"unit1.{axis}_cmd" for axis in self.axes} | self.extra_outputs
        plc = {"name": "plc", "kind": "plc", "source": str(self.program),
               "start_values": {"sp": self.setpoint_m},
               "options": {"protocol": self.protocol, **self.plc, "clock": "virtual",
                           "inputs": {"sp": "unit1.slide_sp", "camera_x": "parcel_x"}, "outputs": outputs}}
        actuator = {"name": "actuator", "kind": "fmu", "source": str(self.actuator),
                    "parameters": {"unit": 1, "command_mode": 3, "initial_slide": 0.5, "initial_tilt": 0.0,
                                   "initial_stroke": 0.1}}
        connections = [{"from": f"plc.{axis}_cmd", "to": f"actuator.{_ACTUATOR_INPUT[axis]}"}
                       for axis in self.axes]
        connections.append({"from": "actuator.s_slide", "to": "plc.camera_x"})
        return Scenario.model_validate({
            "name": name, "start_time": 0.0, "stop_time": self.stop_time_s, "step_size": self.step_size_s,
            "algorithm": "jacobi", "participants": [plc, actuator], "connections": connections,
            "recording": {"variables": self.record, "every": self.record_every}})

    def cosimulation(self, name: str) -> Cosimulation:
        """The master of this loop, built and checked, without recorders."""
        from cosim.master import Cosimulation

        return Cosimulation.from_scenario(self.scenario(name), REPO)
