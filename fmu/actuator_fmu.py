"""FMI 2.0 co-simulation FMU of one PSM actuator-unit over ``fmu.actuator.ActuatorUnit``.

Build with ``cosim build-fmus`` (``fmu/build/actuator.fmu``). The FMU runs inside the host's
Python and imports ``fmu.actuator`` from the installed dem-cosim.

Command modes (parameter ``command_mode``), inputs all SI:

0. accelerations ``a_slide`` (m/s^2), ``alpha_tilt`` (rad/s^2), ``a_lift`` (m/s^2), applied
   during the step they are set for (an agent holding an action for 0.2 s is 4.4.2's mode);
   values beyond Table 4.1 are clipped and raise ``command_clipped``;
1. relative moves ``d_slide`` (m), ``d_tilt`` (rad), ``d_lift`` (m): read every
   ``relative_duration_s`` (0.5 s) and executed as accelerate/decelerate to rest (4.5.1);
   clipped to the unit's range of eq. 4.24 (unit 1) or 4.25 (unit 2);
2. effector setpoint ``set_P_x``, ``set_P_y``, ``set_P_z`` (m): tracked time-optimally
   within the limits (what a PLC drives);
3. axis setpoint ``set_slide`` (m), ``set_tilt`` (rad), ``set_stroke`` (m), positioned
   time-optimally to rest (a drive in positioning mode);
4. the same inputs followed step by step (a drive in cyclic synchronous position mode behind
   a PLC's profile generator): each axis reaches the setpoint at the end of the step, its
   velocity limited by Table 4.1 and changing by at most a_max h per step.

The flags ``limit_flag`` and ``velocity_flag`` report violations since the last command (in
mode 0 every step is a command, so they are per step). The whole unit state is carried in
FMI get/set FMU state (serialisable), so a master can reset or branch the actuator.
"""

from __future__ import annotations

import math
from typing import Any

from pythonfmu import Fmi2Slave

from fmu.actuator import ActuatorUnit, Geometry, Limits
from fmu.fmu_vars import Fmi2Binding, Var

MODES = {0: "acceleration", 1: "relative", 2: "setpoint", 3: "axes_setpoint", 4: "axes_follow"}
_G = Geometry()
_L = Limits()

ACTUATOR_VARIABLES: tuple[Var, ...] = (
    Var("unit", "parameter", "Integer", None, "actuator-unit index: 1 (eq. 4.24 ranges) or 2 (eq. 4.25)"),
    Var("command_mode", "parameter", "Integer", None,
        "0 accelerations, 1 relative moves, 2 effector setpoint, 3 axis setpoint, 4 axis follow"),
    Var("slide_acc_max", "parameter", "Real", "m/s2", "slide acceleration limit (Table 4.1)"),
    Var("tilt_acc_max", "parameter", "Real", "rad/s2", "tilt acceleration limit (Table 4.1)"),
    Var("lift_acc_max", "parameter", "Real", "m/s2", "lift acceleration limit (Table 4.1)"),
    Var("slide_vel_max", "parameter", "Real", "m/s", "slide velocity limit (Table 4.1)"),
    Var("tilt_vel_max", "parameter", "Real", "rad/s", "tilt velocity limit (Table 4.1)"),
    Var("lift_vel_max", "parameter", "Real", "m/s", "lift velocity limit (Table 4.1)"),
    Var("relative_duration_s", "parameter", "Real", "s", "duration of one relative move (4.5.1)"),
    Var("l_end", "parameter", "Real", "m", "end piece length (4.4.1)"),
    Var("l_cylinder", "parameter", "Real", "m", "lifting cylinder length at zero stroke (4.4.1)"),
    Var("h_joint", "parameter", "Real", "m", "tilt joint height above the floor (4.4.1)"),
    Var("stroke_max", "parameter", "Real", "m", "maximum stroke of the lifting cylinder"),
    Var("tilt_max", "parameter", "Real", "rad", "maximum tilt either side of vertical"),
    Var("x_min", "parameter", "Real", "m", "rear end of the slide axis"),
    Var("x_max", "parameter", "Real", "m", "front end of the slide axis"),
    Var("z_origin", "parameter", "Real", "m", "height of the coordinate origin above the floor"),
    Var("initial_slide", "parameter", "Real", "m", "initial slide position"),
    Var("initial_tilt", "parameter", "Real", "rad", "initial tilt angle"),
    Var("initial_stroke", "parameter", "Real", "m", "initial stroke"),
    Var("a_slide", "input", "Real", "m/s2", "slide acceleration (mode 0)"),
    Var("alpha_tilt", "input", "Real", "rad/s2", "tilt angular acceleration (mode 0)"),
    Var("a_lift", "input", "Real", "m/s2", "lift acceleration (mode 0)"),
    Var("d_slide", "input", "Real", "m", "relative slide move (mode 1)"),
    Var("d_tilt", "input", "Real", "rad", "relative tilt move (mode 1)"),
    Var("d_lift", "input", "Real", "m", "relative stroke move (mode 1)"),
    Var("set_P_x", "input", "Real", "m", "effector x setpoint (mode 2)"),
    Var("set_P_y", "input", "Real", "m", "effector y setpoint (mode 2)"),
    Var("set_P_z", "input", "Real", "m", "effector z setpoint (mode 2)"),
    Var("set_slide", "input", "Real", "m", "slide setpoint (modes 3, 4)"),
    Var("set_tilt", "input", "Real", "rad", "tilt setpoint (modes 3, 4)"),
    Var("set_stroke", "input", "Real", "m", "stroke setpoint (modes 3, 4)"),
    Var("P_x", "output", "Real", "m", "effector x (eq. 4.15)"),
    Var("P_y", "output", "Real", "m", "effector y (eq. 4.17)"),
    Var("P_z", "output", "Real", "m", "effector z (eq. 4.18)"),
    Var("v_x", "output", "Real", "m/s", "effector velocity x"),
    Var("v_y", "output", "Real", "m/s", "effector velocity y"),
    Var("v_z", "output", "Real", "m/s", "effector velocity z"),
    Var("v_slide", "output", "Real", "m/s", "slide axis velocity"),
    Var("omega_tilt", "output", "Real", "rad/s", "tilt axis angular velocity"),
    Var("v_lift", "output", "Real", "m/s", "lift axis velocity"),
    Var("s_slide", "output", "Real", "m", "slide axis position"),
    Var("phi_tilt", "output", "Real", "rad", "tilt angle"),
    Var("s_lift", "output", "Real", "m", "stroke"),
    Var("limit_flag", "output", "Boolean", None, "an axis reached an end since the last command"),
    Var("velocity_flag", "output", "Boolean", None, "an axis was asked beyond its velocity limit"),
    Var("command_clipped", "output", "Boolean", None, "the last command was clipped to the limits"),
    Var("at_rest", "output", "Boolean", None, "every axis stands still and no move is pending"),
)

ACTUATOR_DESCRIPTION = "PSM actuator-unit kinematics (reference 4.4.1, Table 4.1), SI units"
ACTUATOR_EXPERIMENT = (0.0, 10.0, 0.02)  # s: start, stop, step


class ActuatorLogic:
    """The actuator FMU without its FMI binding (shared by the FMI 2.0 and 3.0 slaves)."""

    _unit: ActuatorUnit | None

    def _init_values(self) -> None:
        self.unit = 1
        self.command_mode = 0
        self.slide_acc_max, self.tilt_acc_max, self.lift_acc_max = _L.acc()
        self.slide_vel_max, self.tilt_vel_max, self.lift_vel_max = _L.vel()
        self.relative_duration_s = _L.relative_duration_s
        self.l_end, self.l_cylinder, self.h_joint = _G.l_end_m, _G.l_cylinder_m, _G.h_joint_m
        self.stroke_max, self.tilt_max = _G.stroke_max_m, _G.tilt_max_rad
        self.x_min, self.x_max, self.z_origin = _G.x_min_m, _G.x_max_m, _G.z_origin_m
        self.initial_slide, self.initial_tilt, self.initial_stroke = 0.6, 0.0, 0.0
        for name in ("a_slide", "alpha_tilt", "a_lift", "d_slide", "d_tilt", "d_lift",
                     "set_P_x", "set_P_y", "set_P_z", "set_slide", "set_tilt", "set_stroke"):
            setattr(self, name, 0.0)
        self.limit_flag = self.velocity_flag = self.command_clipped = False
        self.at_rest = True
        self._next_relative_t = 0.0
        self._last_setpoint: tuple[float, ...] | None = None
        self._unit = self._make_unit()
        self._update_outputs()
        # setpoints start at the initial pose, so an unconnected setpoint input holds it
        self.set_P_x, self.set_P_y, self.set_P_z = self.P_x, self.P_y, self.P_z
        self.set_slide, self.set_tilt, self.set_stroke = self.s_slide, self.phi_tilt, self.s_lift

    def _make_unit(self) -> ActuatorUnit:
        """An ActuatorUnit from the parameters; a ValueError names the bad parameter."""
        unit = int(self.unit)
        if unit not in (1, 2):
            raise ValueError(f"parameter 'unit' = {unit}: must be 1 or 2 (selects eq. 4.24 or 4.25)")
        mode = int(self.command_mode)
        if mode not in MODES:
            raise ValueError(f"parameter 'command_mode' = {mode}: must be one of "
                             + ", ".join(f"{k} ({v})" for k, v in MODES.items()))
        base = Limits.for_unit(unit)
        limits = Limits(
            slide_acc_m_s2=self.slide_acc_max, tilt_acc_rad_s2=self.tilt_acc_max,
            lift_acc_m_s2=self.lift_acc_max, slide_vel_m_s=self.slide_vel_max,
            tilt_vel_rad_s=self.tilt_vel_max, lift_vel_m_s=self.lift_vel_max,
            hold_s=base.hold_s, relative_duration_s=self.relative_duration_s,
            relative_range=base.relative_range)
        for name in ("slide_acc_max", "tilt_acc_max", "lift_acc_max", "slide_vel_max", "tilt_vel_max",
                     "lift_vel_max", "relative_duration_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"parameter '{name}' = {getattr(self, name)!r}: must be > 0")
        geometry = Geometry(l_end_m=self.l_end, l_cylinder_m=self.l_cylinder, h_joint_m=self.h_joint,
                            stroke_max_m=self.stroke_max, tilt_max_rad=self.tilt_max,
                            x_min_m=self.x_min, x_max_m=self.x_max, z_origin_m=self.z_origin)
        initial = (self.initial_slide, self.initial_tilt, self.initial_stroke)
        try:
            return ActuatorUnit(limits=limits, geometry=geometry, unit=unit, initial_axes=initial)
        except ValueError as exc:
            raise ValueError(f"parameters initial_slide/tilt/stroke = {initial}: {exc}") from exc

    def _start(self, start_time: float, instance_name: str) -> None:
        """Build the unit from the parameters (end of initialisation)."""
        self._unit = self._make_unit()
        self._next_relative_t = -math.inf
        self._last_setpoint = None
        self._update_outputs()

    def _advance(self, t: float, h: float) -> None:
        """Apply the command of the current mode, then move the unit from t to t + h."""
        unit = self._unit
        assert unit is not None
        mode = int(self.command_mode)
        if mode == 0:
            amax = unit.limits.acc()
            raw = (self.a_slide, self.alpha_tilt, self.a_lift)
            frac = [a / m for a, m in zip(raw, amax, strict=True)]
            self.command_clipped = any(abs(f) > 1.0 + 1e-9 for f in frac)
            unit.command_accelerations([min(max(f, -1.0), 1.0) for f in frac], hold_s=h)
        elif mode == 1:
            if self._next_relative_t == -math.inf:
                self._next_relative_t = t
            if t >= self._next_relative_t - 1e-9 * max(1.0, abs(t)):
                rng = unit.limits.relative_range
                frac = [d / r for d, r in zip((self.d_slide, self.d_tilt, self.d_lift), rng, strict=True)]
                self.command_clipped = any(abs(f) > 1.0 + 1e-9 for f in frac)
                unit.command_relative([min(max(f, -1.0), 1.0) for f in frac])
                self._next_relative_t += unit.limits.relative_duration_s
        elif mode == 4:
            self._follow(unit, (self.set_slide, self.set_tilt, self.set_stroke), h)
            self._update_outputs()
            return
        else:
            target = ((self.set_P_x, self.set_P_y, self.set_P_z) if mode == 2
                      else (self.set_slide, self.set_tilt, self.set_stroke))
            if target != self._last_setpoint:  # a new setpoint is a new command; holding it is not
                if mode == 2:
                    unit.command_setpoint(target)
                else:
                    unit.command_axes_setpoint(target)
                self._last_setpoint = target
                self.command_clipped = unit.flags.limit
        unit.step(h)
        self._update_outputs()

    @staticmethod
    def _follow(unit: ActuatorUnit, target: tuple[float, float, float], h: float) -> None:
        """Mode 4: reach ``target`` at the end of the step within the limits (velocity held over it)."""
        lo, hi = unit.geometry.lower(), unit.geometry.upper()
        amax, vmax = unit.limits.acc(), unit.limits.vel()
        unit.stop()  # no pending move: the unit is driven here, axis by axis
        for i, name in enumerate(("slide", "tilt", "lift")):
            goal = min(max(target[i], lo[i]), hi[i])
            if goal != target[i]:
                unit.flags.limit = True
                unit.flags.axes.add(name)
            v_des = (goal - unit.pos[i]) / h
            v = min(max(v_des, unit.vel[i] - amax[i] * h), unit.vel[i] + amax[i] * h)
            if abs(v) > vmax[i]:
                v = math.copysign(vmax[i], v)
                unit.flags.velocity = True
                unit.flags.axes.add(name)
            unit.pos[i] = goal if v == v_des else min(max(unit.pos[i] + v * h, lo[i]), hi[i])
            unit.vel[i] = v
        unit.time_s += h

    def _update_outputs(self) -> None:
        unit = self._unit
        assert unit is not None
        self.P_x, self.P_y, self.P_z = unit.effector_position()
        self.v_x, self.v_y, self.v_z = unit.effector_velocity()
        self.v_slide, self.omega_tilt, self.v_lift = unit.velocities()
        self.s_slide, self.phi_tilt, self.s_lift = unit.axes()
        self.limit_flag, self.velocity_flag = unit.flags.limit, unit.flags.velocity
        self.at_rest = unit.at_rest

    def _logic_state(self) -> dict[str, Any]:
        """Everything that changes during a run (parameters are fixed after initialisation)."""
        assert self._unit is not None
        inputs = {v.name: getattr(self, v.name) for v in ACTUATOR_VARIABLES if v.causality == "input"}
        return {"unit": self._unit.get_state(), "inputs": inputs, "clipped": self.command_clipped,
                "next_relative_t": self._next_relative_t, "last_setpoint": self._last_setpoint}

    def _restore_logic_state(self, state: dict[str, Any]) -> None:
        assert self._unit is not None
        self._unit.set_state(state["unit"])
        for name, value in state["inputs"].items():
            setattr(self, name, value)
        self.command_clipped = state["clipped"]
        self._next_relative_t = state["next_relative_t"]
        self._last_setpoint = state["last_setpoint"]
        self._update_outputs()


class ActuatorFmu(ActuatorLogic, Fmi2Binding, Fmi2Slave):
    """One PSM actuator-unit (slide, tilt, lift) as an FMI 2.0 co-simulation slave."""

    variables = ACTUATOR_VARIABLES
    script = "actuator_fmu.py"
    fmu_description = ACTUATOR_DESCRIPTION
    fmu_experiment = ACTUATOR_EXPERIMENT
