"""The PSM's axis controller (4.1.2) as OB1: per actuator-unit slide, tilt and lift axes.

Each unit ``u`` has an instance block ``DB<10+u-1>`` (tags ``unit<u>.*``) and drive outputs in
Q. Per scan and axis the program

- picks the target: the HMI setpoint (``*_sp``) in manual mode, the RL action
  (``rl.action_vec[3(u-1) : 3u]``, absolute targets) in auto mode, the current position when
  the unit is disabled or faulted;
- clamps it to the software limit switches (``limits`` in the YAML) and latches the axis's
  soft-limit fault bit when the request was outside them (the axis stops at the limit);
- moves the commanded position along a time-optimal trapezoidal profile within the axis's
  acceleration and velocity limits (Table 4.1: slide 1,000 mm/s^2 and 1,000 mm/s, tilt
  0.9 rad/s^2 and 0.36 rad/s, lift 500 mm/s^2 and 360 mm/s): the velocity changes by at most
  ``a_max dt`` per scan and never exceeds ``v_max``;
- writes the commanded position to the drives (Q) and position, velocity, status and fault
  words to the instance block.

E-stop interlock: ``estop_ok`` (%I0.0) is a normally closed channel: 0 is an E-stop. Every
axis then brakes at its maximum deceleration to standstill (stop category 1) and the ESTOP
fault bit latches; a rising edge of ``unit<u>.reset`` while ``estop_ok`` is 1 clears faults.

The camera's parcel position enters as input tags (``parcel_x``, ``parcel_y``, ``parcel_valid``);
it feeds the RL state and reward. RL handshake (``programs/handshake.py``, DB100): a step
request in auto mode sets the targets and completes after ``rl_step_s`` of PLC time with state
(per unit slide, tilt, lift positions, then parcel x, y), reward (parcel progress in x, m) and
done (parcel beyond ``parcel_goal_x_m``, an E-stop, or ``max_steps``). ``safe`` is set while no
episode runs and every axis stands still.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from plc_emulator.errors import PlcConfigError
from plc_emulator.image import ProcessImage
from plc_emulator.programs import Program
from plc_emulator.programs.handshake import (
    CMD_RESET,
    CMD_STEP,
    Handshake,
    StepResult,
    check_handshake_layout,
    handshake_tags,
)

AXES = ("slide", "tilt", "lift")
STATUS_ENABLED, STATUS_AUTO, STATUS_MOVING, STATUS_IN_POSITION, STATUS_ESTOP, STATUS_FAULT = (
    1 << i for i in range(6)
)
FAULT_ESTOP = 1
_SP_TOLERANCE = 1e-6  # m or rad: REAL (float32) setpoints at a limit round to either side of it
FAULT_SOFT_LIMIT = {"slide": 2, "tilt": 4, "lift": 8}
UNIT_TAGS = (
    "slide_sp",
    "tilt_sp",
    "lift_sp",
    "enable",
    "auto",
    "reset",
    "slide_pos",
    "tilt_pos",
    "lift_pos",
    "slide_vel",
    "tilt_vel",
    "lift_vel",
    "status",
    "fault",
    "slide_cmd",
    "tilt_cmd",
    "lift_cmd",
    "drives_on",
)


@dataclass(frozen=True)
class AxisLimits:
    """Dynamics (Table 4.1) and software limit switches of one axis, SI units."""

    a_max: float
    """m/s^2 or rad/s^2"""
    v_max: float
    """m/s or rad/s"""
    lo: float
    """lower software limit (m or rad)"""
    hi: float
    """upper software limit (m or rad)"""


DEFAULT_LIMITS = {
    "slide": AxisLimits(1.0, 1.0, 0.0, 3.5),
    "tilt": AxisLimits(0.9, 0.36, -math.radians(20.0), math.radians(20.0)),
    "lift": AxisLimits(0.5, 0.36, 0.0, 0.55),
}


def ramp_step(pos: float, vel: float, target: float, lim: AxisLimits, dt: float) -> tuple[float, float]:
    """One scan of the time-optimal trapezoidal profile toward ``target``; returns (pos, vel).

    The wanted velocity is the largest one from which the axis can still stop at the target
    when it brakes by ``a_max dt`` per scan (``v^2 / 2a + v dt / 2 = |e|``), evaluated half a
    scan ahead and capped at ``v_max``; the velocity moves toward it by at most ``a_max dt``
    and the position integrates the trapezoid. The last fraction of a scan snaps onto the
    target. (The continuous ``sqrt(2 a |e|)`` overshoots by ``v_max dt / 2``.)
    """
    dv_max = lim.a_max * dt
    e = target - pos
    if abs(e) <= 0.5 * dv_max * dt and abs(vel) <= dv_max:
        return target, 0.0
    e_ahead = e - 0.5 * vel * dt
    h = 0.5 * dv_max
    v_stop = -h + math.sqrt(h * h + 2.0 * lim.a_max * abs(e_ahead))
    v_want = math.copysign(min(lim.v_max, v_stop), e_ahead)
    v_new = vel + max(-dv_max, min(dv_max, v_want - vel))
    return pos + 0.5 * (vel + v_new) * dt, v_new


def brake_step(pos: float, vel: float, lim: AxisLimits, dt: float) -> tuple[float, float]:
    """One scan of braking at full deceleration to standstill (E-stop, stop category 1)."""
    dv = lim.a_max * dt
    v_new = 0.0 if abs(vel) <= dv else vel - math.copysign(dv, vel)
    return pos + 0.5 * (vel + v_new) * dt, v_new


def _limits_from(parameters: Mapping[str, Any], problems: list[str]) -> dict[str, AxisLimits]:
    raw = parameters.get("limits") or {}
    out = {}
    for axis in AXES:
        base = DEFAULT_LIMITS[axis]
        given = raw.get(axis, {})
        unknown = set(given) - {"a_max", "v_max", "lo", "hi"}
        if unknown:
            problems.append(f"parameters.limits.{axis}: unknown {sorted(unknown)} (a_max, v_max, lo, hi)")
        lim = AxisLimits(**{**base.__dict__, **{k: float(v) for k, v in given.items() if k not in unknown}})
        if not (lim.a_max > 0 and lim.v_max > 0 and lim.lo < lim.hi):
            problems.append(f"parameters.limits.{axis}: need a_max > 0, v_max > 0 and lo < hi, got {lim}")
        out[axis] = lim
    return out


class PsmProgram(Program):
    """OB1 of the PSM: axis control for ``n_units`` actuator-units, E-stop, RL handshake."""

    def __init__(self, image: ProcessImage, parameters: Mapping[str, Any], cycle_time_s: float):
        self.n_units = int(parameters.get("n_units", 2))
        self.required_tags = (
            ["estop_ok", "parcel_x", "parcel_y", "parcel_valid"]
            + [f"unit{u}.{n}" for u in range(1, self.n_units + 1) for n in UNIT_TAGS]
            + [t.name for t in handshake_tags()]
        )
        super().__init__(image, parameters, cycle_time_s)
        problems: list[str] = []
        self.limits = _limits_from(parameters, problems)
        self.rl_step_s = float(parameters.get("rl_step_s", 0.5))
        self.goal_x_m = float(parameters.get("parcel_goal_x_m", 3.0))
        self.max_steps = int(parameters.get("max_steps", 200))
        if self.rl_step_s < cycle_time_s:
            problems.append(
                f"parameters.rl_step_s: {self.rl_step_s} s is shorter than one cycle ({cycle_time_s} s)"
            )
        if problems:
            raise PlcConfigError("psm program", problems)
        check_handshake_layout(image, int(parameters.get("handshake_db", 100)))
        g, s = image.getter, image.setter
        self._estop_ok, self._px, self._py, self._pvalid = (
            g("estop_ok"),
            g("parcel_x"),
            g("parcel_y"),
            g("parcel_valid"),
        )
        self._u: list[dict[str, Callable[[], Any]]] = []
        self._uset: list[dict[str, Callable[[Any], None]]] = []
        for u in range(1, self.n_units + 1):
            self._u.append({n: g(f"unit{u}.{n}") for n in UNIT_TAGS})
            self._uset.append({n: s(f"unit{u}.{n}") for n in UNIT_TAGS})
        # per unit and axis, the bound accessors the scan uses (no name lookups in the hot loop)
        self._axes = [
            [
                (
                    i,
                    self.limits[a],
                    FAULT_SOFT_LIMIT[a],
                    get[f"{a}_pos"],
                    get[f"{a}_vel"],
                    get[f"{a}_sp"],
                    put[f"{a}_pos"],
                    put[f"{a}_vel"],
                    put[f"{a}_cmd"],
                )
                for i, a in enumerate(AXES)
            ]
            for get, put in zip(self._u, self._uset, strict=True)
        ]
        self.startup()

    def startup(self) -> None:
        """OB100: positions start at the commanded outputs (retained drives), no episode, safe."""
        self.hs = Handshake(self.image)
        self._reset_prev = [False] * self.n_units
        self._rl_targets: list[list[float] | None] = [None] * self.n_units
        self._rl_remaining_s: float | None = None
        self._episode_active = False
        self._last_parcel_x = 0.0
        for u in range(self.n_units):
            get, put = self._u[u], self._uset[u]
            for axis in AXES:
                lim = self.limits[axis]
                pos = min(max(float(get[f"{axis}_cmd"]()), lim.lo), lim.hi)
                put[f"{axis}_pos"](pos)
                put[f"{axis}_vel"](0.0)
        self.hs.set_safe(True)

    def get_state(self) -> object:
        """The RL request in progress and the edge memory of the reset buttons."""
        return copy.deepcopy(
            (
                self.hs.busy_seq,
                self._reset_prev,
                self._rl_targets,
                self._rl_remaining_s,
                self._episode_active,
                self._last_parcel_x,
            )
        )

    def set_state(self, state: object) -> None:
        (
            self.hs.busy_seq,
            self._reset_prev,
            self._rl_targets,
            self._rl_remaining_s,
            self._episode_active,
            self._last_parcel_x,
        ) = copy.deepcopy(state)  # type: ignore[misc]

    # -- OB1 ------------------------------------------------------------------------------------
    def cycle(self, t_s: float, dt_s: float) -> None:
        estop = not self._estop_ok()
        request = self.hs.poll()
        if request is not None:
            self._start_request(request)
        all_still = True
        for u in range(self.n_units):
            all_still &= self._unit_cycle(u, estop, dt_s)
        if self._rl_remaining_s is not None:
            self._rl_remaining_s -= dt_s
            if self._rl_remaining_s <= 1e-12 or estop:
                self._finish_step(estop)
        self.hs.set_safe(all_still and not self._episode_active)

    def _unit_cycle(self, u: int, estop: bool, dt: float) -> bool:
        get, put = self._u[u], self._uset[u]
        fault = int(get["fault"]())
        reset = bool(get["reset"]())
        if reset and not self._reset_prev[u] and not estop:
            fault = 0
        self._reset_prev[u] = reset
        if estop:
            fault |= FAULT_ESTOP
        enabled, auto = bool(get["enable"]()), bool(get["auto"]())
        active = enabled and not (fault & FAULT_ESTOP)
        still, in_pos = True, True
        rl = self._rl_targets[u]
        for i, lim, limit_bit, get_pos, get_vel, get_sp, set_pos, set_vel, set_cmd in self._axes[u]:
            pos, vel = get_pos(), get_vel()
            if estop:
                pos, vel = brake_step(pos, vel, lim, dt)
                target = pos
            else:
                want = (rl[i] if rl is not None else pos) if auto else get_sp()
                if not active:
                    want = pos + vel * abs(vel) / (2.0 * lim.a_max)  # controlled stop: the braking point
                target = min(max(want, lim.lo), lim.hi)
                if active and abs(target - want) > _SP_TOLERANCE:  # a REAL setpoint at the limit is no fault
                    fault |= limit_bit
                pos, vel = ramp_step(pos, vel, target, lim, dt)
            set_pos(pos)
            set_vel(vel)
            set_cmd(pos)
            still &= vel == 0.0
            in_pos &= vel == 0.0 and abs(pos - target) < 1e-9
        status = (
            (STATUS_ENABLED if active else 0)
            | (STATUS_AUTO if auto else 0)
            | (0 if still else STATUS_MOVING)
            | (STATUS_IN_POSITION if in_pos else 0)
            | (STATUS_ESTOP if estop else 0)
            | (STATUS_FAULT if fault else 0)
        )
        put["status"](status)
        put["fault"](fault)
        put["drives_on"](active or not still)
        return still

    # -- RL handshake ---------------------------------------------------------------------------
    def _start_request(self, request: tuple[int, int, int, list[float]]) -> None:
        command, _seed, _action, vec = request
        if command == CMD_RESET:
            self._episode_active = True
            self._rl_targets = [None] * self.n_units
            self._last_parcel_x = float(self._px())
            self.hs.publish(StepResult(self._state(), 0.0, False), new_episode=True)
        elif command == CMD_STEP and self._episode_active:
            self._rl_targets = [vec[3 * u : 3 * u + 3] for u in range(self.n_units)]
            self._rl_remaining_s = self.rl_step_s
        else:
            self.hs.publish(StepResult(self._state(), 0.0, True))

    def _finish_step(self, estop: bool) -> None:
        self._rl_remaining_s = None
        x = float(self._px())
        reward, self._last_parcel_x = x - self._last_parcel_x, x
        steps = int(self.image["rl.step"]) + 1
        done = estop or (bool(self._pvalid()) and x >= self.goal_x_m)
        truncated = not done and steps >= self.max_steps
        if done or truncated:
            self._episode_active = False
        self.hs.publish(StepResult(self._state(), reward, done, truncated))

    def _state(self) -> list[float]:
        state = [float(self._u[u][f"{axis}_pos"]()) for u in range(self.n_units) for axis in AXES]
        return state + [float(self._px()), float(self._py())]
