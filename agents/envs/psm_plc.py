"""The single-actuation agent driving the PSM through its PLC: handshake, PLC axes, actuator FMU, parcel.

A lock-step co-simulation of three parts, the agent reaching the PLC only through DB100:

    agent (policy dir) --action_vec (axis targets), S7 DB100--> soft-PLC (programs/psm.py)
    PLC --unit1.*_cmd (QD0..QD8), every 20 ms--> actuator FMU (fmpy, command_mode 4: follow)
    FMU effector P --> parcel model of the simplified task (push when in the zone behind it)
    parcel x, y --camera tags %ID4, %ID8--> PLC (reward: parcel progress; done past 3 m)

The single-actuation agent was trained with acceleration actions (27 = 3^3 of -1, 0, +1 x
a_max for 0.2 s). The PSM program takes absolute axis targets, so an action becomes the axis
position it would lead to, ``q + v T + a a_max T^2 / 2``, continued by the velocity it would
leave, ``+ (v + a a_max T) T`` (so a unit that should keep moving is not braked to a stop).
The PLC clamps every target to its software limit switches and latches the axis's fault bit:
it, not the agent, has the last word on the limits. Units: SI (m, rad, s).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agents.envs.psm_single import SingleActuationParams, decode_action
from fmu.actuator import Geometry, Limits
from plc_emulator.host import ServeOptions, SoftPlc

ROOT = Path(__file__).resolve().parents[2]
PSM_YAML = ROOT / "plc_emulator" / "programs" / "psm.yaml"
CHUNK_SCANS = 20  # 1 ms scans per FMU step (20 ms, as scenarios/psm_virtual_commissioning.yaml)


@dataclass
class PsmPlcEpisode:
    """What one episode through the PLC did."""

    parcel_x_m: list[float] = field(default_factory=list)
    axes: list[tuple[float, float, float]] = field(default_factory=list)
    """FMU axis positions (slide m, tilt rad, stroke m) after every 20 ms."""
    faults: int = 0
    """OR of the PLC's unit-1 fault words (bit 1 slide, 2 tilt, 3 lift soft limit)."""
    success: bool = False
    steps: int = 0


class PsmPlcCoSim:
    """The PSM soft-PLC, one actuator FMU and the parcel model, stepped by agent actions."""

    def __init__(
        self,
        params: SingleActuationParams | None = None,
        seed: int = 0,
        plc_yaml: Path = PSM_YAML,
        fmu_path: Path | None = None,
    ):
        import tempfile

        if fmu_path is None:  # fmu/build/actuator.fmu, built (or rebuilt) when missing or stale
            from fmu.build import build_fmu

            fmu_path = build_fmu("actuator")

        import yaml

        self.p = params or SingleActuationParams()
        self.geometry = self.p.geometry.with_origin_at(self.p.start_m, self.p.start_stroke_m)
        self.start_axes = self.geometry.inverse(self.p.start_m)
        self.limits = Limits.for_unit(1)
        self.rng = np.random.default_rng(seed)
        data = yaml.safe_load(Path(plc_yaml).read_text())
        data["parameters"].update(
            rl_step_s=self.p.step_s, max_steps=self.p.max_steps, parcel_goal_x_m=self.p.goal_x_m
        )
        data["clock"] = "virtual"
        self._tmp = tempfile.TemporaryDirectory()
        path = Path(self._tmp.name) / "psm_single.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        self.plc = SoftPlc(path, ServeOptions(s7="127.0.0.1:0")).start()
        self.tags = self.plc.runtime.image.tags
        import snap7

        self.client = snap7.Client()
        self.client.connect("127.0.0.1", 0, 1, self.plc.s7_address[1])
        self.seq = 0
        self._open_fmu(fmu_path)

    # -- wire helpers: every PLC access is an S7 request ------------------------------------------
    def _write(self, name: str, value: float | int | bool) -> None:
        from snap7.util import set_bool, set_real

        tag = self.tags[name]
        area = self._area(tag)
        if tag.datatype == "BOOL":
            buf = bytearray(self.client.read_area(area, tag.key[1], tag.offset, 1))
            set_bool(buf, 0, tag.bit, bool(value))
        else:
            buf = bytearray(4)
            set_real(buf, 0, float(value))
        self.client.write_area(area, tag.key[1], tag.offset, buf)

    def _read_real(self, name: str, count: int = 1) -> list[float]:
        tag = self.tags[name]
        data = self.client.read_area(self._area(tag), tag.key[1], tag.offset, 4 * count)
        return list(struct.unpack(f">{count}f", data))

    def _read_word(self, name: str) -> int:
        tag = self.tags[name]
        return struct.unpack(">H", self.client.read_area(self._area(tag), tag.key[1], tag.offset, 2))[0]

    def _area(self, tag):
        from snap7.type import Area

        return {"I": Area.PE, "Q": Area.PA, "M": Area.MK, "DB": Area.DB}[tag.key[0]]

    def _advance(self, k: int) -> None:
        self.client.db_write(1, 0, bytearray(struct.pack(">i", k)))  # sys.advance: k lock-step scans

    def _handshake(self, command: int, vec: list[float]) -> tuple[int, float, bool]:
        """Write the agent block (no scans yet); returns the request's sequence number."""
        self.seq += 1
        vec = (list(vec) + [0.0] * 6)[:6]
        self.client.db_write(100, 0, bytearray(struct.pack(">iiiii6f", self.seq, 0, command, 0, 0, *vec)))
        return self.seq

    def _result(self) -> tuple[int, float, bool]:
        data = self.client.db_read(100, 44, 12)
        state_seq, reward, flags = struct.unpack(">ifB", data[:9])
        return state_seq, reward, bool(flags & 1)

    # -- the actuator FMU -----------------------------------------------------------------------
    def _open_fmu(self, path: Path) -> None:
        from fmpy import extract, read_model_description

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self._fmu_args = {
            "guid": md.guid,
            "unzipDirectory": extract(str(path), unzipdir=self._tmp.name + "/fmu"),
            "modelIdentifier": md.coSimulation.modelIdentifier,
            "instanceName": "actuator1",
        }
        self.fmu = None

    def _setup_fmu(self) -> None:
        """A fresh FMU instance per episode, at the start position (fmi2Reset keeps this FMU's state)."""
        from fmpy.fmi2 import FMU2Slave

        g, s = self.geometry, self.start_axes
        if self.fmu is not None:
            self.fmu.terminate()
            self.fmu.freeInstance()
        self.fmu = FMU2Slave(**self._fmu_args)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.setInteger([self.vr["unit"], self.vr["command_mode"]], [1, 4])
        names = ["z_origin", "initial_slide", "initial_tilt", "initial_stroke"]
        self.fmu.setReal([self.vr[n] for n in names], [g.z_origin_m, *s])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def _fmu_out(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    # -- episodes -------------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Bring unit 1 to the start position in manual mode, then start an RL episode in auto mode."""
        self._write("unit1.auto", False)
        for axis, q in zip(("slide", "tilt", "lift"), self.start_axes, strict=True):
            self._write(f"unit1.{axis}_sp", q)
        self._write("unit2.enable", False)
        for _ in range(500):  # at most 10 s of PLC time to bring the unit back to the start
            self._advance(CHUNK_SCANS)
            if all(abs(a - b) < 1e-4 for a, b in zip(self._plc_axes(), self.start_axes, strict=True)):
                break
        else:
            raise RuntimeError(f"the PSM PLC did not bring unit 1 to its start axes {self.start_axes}")
        self._write("unit1.reset", True)  # a rising edge acknowledges the last episode's limit faults
        self._advance(1)
        self._write("unit1.reset", False)
        self._setup_fmu()  # the drive starts where the PLC's profile stands
        self.parcel = np.array(self.p.parcel_m, dtype=float)
        self._camera()
        self._write("unit1.auto", True)
        seq = self._handshake(2, [])
        self._advance(1)
        assert self._result()[0] == seq, "the PSM program did not answer the reset"
        self.episode = PsmPlcEpisode()
        return self._obs()

    def _plc_axes(self) -> list[float]:
        return self._read_real("unit1.slide_cmd", 3)

    def _follow(self, k: int) -> None:
        """k PLC scans, then the FMU follows the drive setpoints for the same time."""
        self._advance(k)
        cmd = self._plc_axes()
        self.fmu.setReal([self.vr[n] for n in ("set_slide", "set_tilt", "set_stroke")], cmd)
        dt = k * self.plc.runtime.config.cycle_time_s
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=dt)
        self.t += dt

    def _camera(self) -> None:
        self._write("parcel_x", self.parcel[0])
        self._write("parcel_y", self.parcel[1])
        self._write("parcel_valid", True)

    def _obs(self) -> np.ndarray:
        px, py, pz, vs, vl, om = self._fmu_out("P_x", "P_y", "P_z", "v_slide", "v_lift", "omega_tilt")
        return np.array([px, py, pz, vs, vl, om, *self.parcel], dtype=np.float32)

    def targets(self, action: int) -> list[float]:
        """Axis targets (slide m, tilt rad, stroke m) for an acceleration action (module docstring)."""
        q = self._fmu_out("s_slide", "phi_tilt", "s_lift")
        v = self._fmu_out("v_slide", "omega_tilt", "v_lift")
        T = self.p.step_s
        out = []
        for qi, vi, ai, am in zip(q, v, decode_action(action), self.limits.acc(), strict=True):
            v_new = vi + ai * am * T
            out.append(qi + vi * T + 0.5 * ai * am * T * T + v_new * T)
        return out

    def step_targets(self, targets: list[float]) -> tuple[np.ndarray, bool]:
        """One agent step of ``step_s`` with the given absolute axis targets; returns (obs, done)."""
        seq = self._handshake(1, targets)
        n = round(self.p.step_s / self.plc.runtime.config.cycle_time_s)
        for _ in range(0, n, CHUNK_SCANS):
            self._follow(CHUNK_SCANS)
            self.episode.axes.append(tuple(self._fmu_out("s_slide", "phi_tilt", "s_lift")))
        state_seq, _, done = self._result()
        if state_seq != seq:
            raise RuntimeError(
                f"the PSM program did not complete step {seq} after {n} scans (state_seq {state_seq})"
            )
        if self._in_zone():
            self.parcel[0] += self.rng.uniform(*self.p.push_m)
        self._camera()
        ep = self.episode
        ep.steps += 1
        ep.faults |= self._read_word("unit1.fault")
        ep.parcel_x_m.append(float(self.parcel[0]))
        ep.success = bool(self.parcel[0] > self.p.goal_x_m)
        return self._obs(), done or ep.success or ep.steps >= self.p.max_steps

    def _in_zone(self) -> bool:
        x, y, z = self._fmu_out("P_x", "P_y", "P_z")
        behind = self.parcel[0] - x
        p = self.p
        return (
            p.zone_behind_m[0] <= behind <= p.zone_behind_m[1]
            and abs(y - self.parcel[1]) <= p.zone_half_width_m
            and z >= self.parcel[2] - p.zone_below_m
        )

    def run_policy(self, policy) -> PsmPlcEpisode:
        """One greedy episode of ``policy`` (agents.policy.Policy) through the PLC."""
        obs, done = self.reset(), False
        while not done:
            obs, done = self.step_targets(self.targets(int(policy.act(obs, deterministic=True))))
        return self.episode

    def close(self) -> None:
        self.client.disconnect()
        if self.fmu is not None:
            self.fmu.terminate()
            self.fmu.freeInstance()
        self.plc.close()
        self._tmp.cleanup()


__all__ = ["PsmPlcCoSim", "PsmPlcEpisode", "Geometry"]
