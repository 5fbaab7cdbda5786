"""Kinematics of one PSM actuator-unit: slide, tilt and lift axes (reference 4.4.1, eqs 4.9-4.18).

Plain Python (no numpy needed), SI units inside: metres, seconds, radians. The three axes are
always ordered (slide, tilt, lift), as the actions of 4.5.1 are (a_x, a_omega, a_z):

- slide: linear position ``x`` of the unit along the table (m), eq. 4.15 ``P_x = s_slide``;
- tilt: angle ``phi`` of the lifting unit about its joint (rad), within +-20 deg;
- lift: stroke of the lifting cylinder (m), 0 to 0.55 m.

The effector position follows eqs 4.16-4.18 with ``l = l_end + l_cylinder + stroke``::

    P_y = sin(phi) l,    P_z = cos(phi) l + h_joint - z_origin

``z_origin`` is the height of the coordinate origin above the floor (4.4.1: "the origin in
Z-direction is changed to e.g. the height of the film"); it is 0 by default.

Three command modes, each replacing the previous one:

(a) ``command_accelerations((-1|0|1,)*3)``: full acceleration per axis held for ``hold_s``
    (0.2 s, 4.4.2), then coasting at constant velocity;
(b) ``command_relative(r3)`` with r in [-1, 1]^3: move by ``r * relative_range`` within
    ``relative_duration_s`` (0.5 s): accelerate for half of it, decelerate for the other half,
    end at rest (4.5.1, ranges of eqs 4.24 for unit 1 and 4.25 for unit 2);
(c) ``command_setpoint(p3)``: track an absolute effector position (m) time-optimally within
    the acceleration and velocity limits of Table 4.1 (a PLC or a script drives it).

``step(dt)`` advances by any ``dt``. The unit never leaves its range: an axis that reaches an
end stops there and raises ``flags.limit``; an axis asked to exceed its maximum velocity runs
at the maximum and raises ``flags.velocity``. Flags are cleared by each new command.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

AXES = ("slide", "tilt", "lift")
_EPS = 1e-12


@dataclass(frozen=True)
class Geometry:
    """Dimensions and travel ranges of one actuator-unit (4.4.1, Fig. 4.14)."""

    l_end_m: float = 0.150
    """Length of the end piece carrying the effector."""
    l_cylinder_m: float = 0.966
    """Length of the lifting cylinder at zero stroke."""
    h_joint_m: float = 0.350
    """Mounting height of the tilt joint above the floor."""
    stroke_max_m: float = 0.550
    """Maximum stroke of the lifting cylinder (the stroke ranges from 0)."""
    tilt_max_rad: float = math.radians(20.0)
    """Maximum tilt angle either side of vertical."""
    x_min_m: float = 0.0
    """Rear end of the slide axis (the front of the PSM is x = 0)."""
    x_max_m: float = 3.5
    """Front end of the slide axis (the film is 3500 mm long)."""
    z_origin_m: float = 0.0
    """Height of the coordinate origin above the floor; P_z is measured from it."""

    def lower(self) -> tuple[float, float, float]:
        """Lower end of each axis (slide m, tilt rad, lift m)."""
        return (self.x_min_m, -self.tilt_max_rad, 0.0)

    def upper(self) -> tuple[float, float, float]:
        """Upper end of each axis (slide m, tilt rad, lift m)."""
        return (self.x_max_m, self.tilt_max_rad, self.stroke_max_m)

    def forward(self, axes: Sequence[float]) -> tuple[float, float, float]:
        """Effector position (m) from axis positions (slide m, tilt rad, stroke m): eqs 4.15-4.18."""
        x, phi, stroke = axes
        l = self.l_end_m + self.l_cylinder_m + stroke
        return (x, math.sin(phi) * l, math.cos(phi) * l + self.h_joint_m - self.z_origin_m)

    def inverse(self, p: Sequence[float]) -> tuple[float, float, float]:
        """Axis positions (slide m, tilt rad, stroke m) that put the effector at ``p`` (m), unclamped."""
        x, y, z = p
        dz = z + self.z_origin_m - self.h_joint_m
        return (x, math.atan2(y, dz), math.hypot(y, dz) - self.l_end_m - self.l_cylinder_m)

    def reachable(self, p: Sequence[float], margin: float = 0.0) -> bool:
        """Whether the effector can reach ``p`` (m) with every axis ``margin`` (fraction) inside its range."""
        axes = self.inverse(p)
        for q, lo, hi in zip(axes, self.lower(), self.upper(), strict=True):
            pad = margin * (hi - lo)
            if not lo + pad <= q <= hi - pad:
                return False
        return True

    def with_origin_at(self, p: Sequence[float], stroke_m: float) -> Geometry:
        """This geometry with ``z_origin_m`` chosen so that ``p`` (m) is reached at ``stroke_m``."""
        x, y, z = p
        l = self.l_end_m + self.l_cylinder_m + stroke_m
        if abs(y) >= l:
            raise ValueError(f"with_origin_at: |P_y| = {abs(y)} m exceeds the lifting unit's length {l} m")
        dz = math.sqrt(l * l - y * y)
        return replace(self, z_origin_m=dz + self.h_joint_m - z)


@dataclass(frozen=True)
class Limits:
    """Dynamics of the three axes (Table 4.1) and the timing of the command modes."""

    slide_acc_m_s2: float = 1.0
    tilt_acc_rad_s2: float = 0.9
    lift_acc_m_s2: float = 0.5
    slide_vel_m_s: float = 1.0
    tilt_vel_rad_s: float = 0.36
    lift_vel_m_s: float = 0.36
    hold_s: float = 0.2
    """How long an acceleration command of mode (a) is held (4.4.2)."""
    relative_duration_s: float = 0.5
    """Duration of one relative move of mode (b): half accelerating, half decelerating (4.5.1)."""
    relative_range: tuple[float, float, float] = (0.0625, 0.03125, 0.009375)
    """Largest relative move per command (slide m, tilt rad, lift m): eq. 4.24 (unit 1)."""

    @classmethod
    def for_unit(cls, unit: int) -> Limits:
        """The limits of unit 1 (eq. 4.24) or unit 2 (eq. 4.25, larger relative moves)."""
        if unit == 1:
            return cls()
        if unit == 2:
            return cls(relative_range=(0.125, 0.05625, 0.01875))
        raise ValueError(f"Limits.for_unit: unit must be 1 or 2, got {unit!r}")

    def acc(self) -> tuple[float, float, float]:
        """Acceleration limit of each axis (m/s^2, rad/s^2, m/s^2)."""
        return (self.slide_acc_m_s2, self.tilt_acc_rad_s2, self.lift_acc_m_s2)

    def vel(self) -> tuple[float, float, float]:
        """Velocity limit of each axis (m/s, rad/s, m/s)."""
        return (self.slide_vel_m_s, self.tilt_vel_rad_s, self.lift_vel_m_s)


@dataclass
class Flags:
    """Violations since the last command; ``axes`` names the axes concerned."""

    limit: bool = False
    """An axis reached the end of its range (or a command asked for a point beyond it)."""
    velocity: bool = False
    """An axis was asked to exceed its maximum velocity."""
    axes: set[str] = field(default_factory=set)

    @property
    def any(self) -> bool:
        """Whether any violation occurred."""
        return self.limit or self.velocity


@dataclass
class _Plan:
    """The motion being executed: mode, per-axis accelerations or targets, elapsed time (s)."""

    mode: str = "idle"  # idle | accel | relative | setpoint
    acc: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    acc2: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    target: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    elapsed_s: float = 0.0


class ActuatorUnit:
    """One actuator-unit: three axes with the limits of Table 4.1 and the geometry of 4.4.1.

    ``initial`` is the effector position (m) or, with ``initial_axes``, the axis positions
    (slide m, tilt rad, stroke m). The unit starts at rest.
    """

    def __init__(
        self,
        limits: Limits | None = None,
        geometry: Geometry | None = None,
        unit: int = 1,
        initial: Sequence[float] | None = None,
        initial_axes: Sequence[float] | None = None,
    ):
        self.limits = limits if limits is not None else Limits.for_unit(unit)
        self.geometry = geometry if geometry is not None else Geometry()
        self.unit = unit
        if initial is not None and initial_axes is not None:
            raise ValueError("ActuatorUnit: give either initial (effector position) or initial_axes")
        if initial is not None:
            axes = self.geometry.inverse(initial)
        elif initial_axes is not None:
            axes = tuple(float(v) for v in initial_axes)
        else:
            axes = (self.geometry.x_min_m, 0.0, 0.0)
        bad = [
            f"{n}={q:.6g} not in [{lo:.6g}, {hi:.6g}]"
            for n, q, lo, hi in zip(AXES, axes, self.geometry.lower(), self.geometry.upper(), strict=True)
            if not lo - 1e-9 <= q <= hi + 1e-9
        ]
        if bad:
            raise ValueError(f"ActuatorUnit: initial position out of range ({'; '.join(bad)}); "
                             "move it inside or change Geometry (e.g. z_origin_m)")
        self.pos = [min(max(q, lo), hi) for q, lo, hi in
                    zip(axes, self.geometry.lower(), self.geometry.upper(), strict=True)]
        self.vel = [0.0, 0.0, 0.0]
        self.time_s = 0.0
        self.flags = Flags()
        self._plan = _Plan()

    # ----------------------------------------------------------------- commands
    def command_accelerations(self, a3: Sequence[float], hold_s: float | None = None) -> None:
        """Mode (a): accelerate each axis at ``a * a_max`` (a in {-1, 0, 1}, or any value in [-1, 1]).

        Held for ``hold_s`` (default ``limits.hold_s``, 0.2 s), then the axes coast.
        """
        a3 = _check3("command_accelerations", a3, -1.0, 1.0)
        self._new_command("accel")
        self._plan.acc = [a * am for a, am in zip(a3, self.limits.acc(), strict=True)]
        self._plan.target = [self.limits.hold_s if hold_s is None else float(hold_s)] * 3

    def command_relative(self, r3: Sequence[float]) -> None:
        """Mode (b): move by ``r * relative_range`` (r in [-1, 1]^3) and end at rest after
        ``relative_duration_s``. A move beyond an axis end is shortened to the end (flag ``limit``).
        """
        r3 = _check3("command_relative", r3, -1.0, 1.0)
        self._new_command("relative")
        target = [q + r * rng for q, r, rng in zip(self.pos, r3, self.limits.relative_range, strict=True)]
        self._plan_move(self._clamp_target(target))

    def command_setpoint(self, p3: Sequence[float]) -> None:
        """Mode (c): track the effector position ``p3`` (m) within Table 4.1's limits.

        A setpoint outside the workspace is replaced by the nearest axis positions (flag ``limit``).
        """
        p3 = _check3("command_setpoint", p3)
        self.command_axes_setpoint(self.geometry.inverse(p3))

    def command_axes_setpoint(self, q3: Sequence[float]) -> None:
        """Mode (c) in axis coordinates (slide m, tilt rad, stroke m)."""
        q3 = _check3("command_axes_setpoint", q3)
        self._new_command("setpoint")
        self._plan.target = self._clamp_target(q3)

    def stop(self) -> None:
        """Hold the current velocities (no acceleration): the idle mode."""
        self._new_command("idle")

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float) -> None:
        """Advance the unit by ``dt`` seconds (any positive value)."""
        if not dt >= 0.0:
            raise ValueError(f"ActuatorUnit.step: dt must be >= 0 s, got {dt!r}")
        left = float(dt)
        while left > _EPS:
            plan = self._plan
            if plan.mode == "setpoint":
                h = min(left, 1e-3)
                self._setpoint_substep(h)
            else:
                h = min(left, self._segment_left())
                if h <= _EPS:  # a remainder of dt below resolution: take it whole
                    h = left
                self._integrate(self._segment_acc(), h)
                plan.elapsed_s += h
                self._end_of_segment()
            left -= h
            self.time_s += h

    # ------------------------------------------------------------------ outputs
    def effector_position(self) -> tuple[float, float, float]:
        """Effector position (P_x, P_y, P_z) in m (eqs 4.15-4.18)."""
        return self.geometry.forward(self.pos)

    def effector_velocity(self) -> tuple[float, float, float]:
        """Effector velocity (m/s) from the axis velocities (the Jacobian of eqs 4.15-4.18)."""
        _, phi, stroke = self.pos
        v_slide, omega, v_lift = self.vel
        l = self.geometry.l_end_m + self.geometry.l_cylinder_m + stroke
        c, s = math.cos(phi), math.sin(phi)
        return (v_slide, c * l * omega + s * v_lift, -s * l * omega + c * v_lift)

    def axes(self) -> tuple[float, float, float]:
        """Axis positions (slide m, tilt rad, stroke m)."""
        return tuple(self.pos)  # type: ignore[return-value]

    def velocities(self) -> tuple[float, float, float]:
        """Axis velocities (v_slide m/s, omega_tilt rad/s, v_lift m/s)."""
        return tuple(self.vel)  # type: ignore[return-value]

    @property
    def at_rest(self) -> bool:
        """Whether every axis stands still and no move is pending."""
        if any(abs(v) > 1e-12 for v in self.vel):
            return False
        if self._plan.mode == "setpoint":
            return self._at_target()
        return not any(abs(a) > 0 for a in self._segment_acc())

    def get_state(self) -> dict:
        """Everything needed to continue later (for FMI get/setFMUstate and checkpoints)."""
        return {"pos": list(self.pos), "vel": list(self.vel), "time_s": self.time_s,
                "flags": {"limit": self.flags.limit, "velocity": self.flags.velocity,
                          "axes": sorted(self.flags.axes)},
                "plan": asdict(self._plan)}

    def set_state(self, state: dict) -> None:
        """Restore a state made by ``get_state``."""
        self.pos = [float(v) for v in state["pos"]]
        self.vel = [float(v) for v in state["vel"]]
        self.time_s = float(state["time_s"])
        f = state["flags"]
        self.flags = Flags(limit=bool(f["limit"]), velocity=bool(f["velocity"]), axes=set(f["axes"]))
        self._plan = _Plan(**state["plan"])

    # ---------------------------------------------------------------- internals
    def _new_command(self, mode: str) -> None:
        self.flags = Flags()
        self._plan = _Plan(mode=mode)

    def _flag(self, kind: str, i: int) -> None:
        setattr(self.flags, kind, True)
        self.flags.axes.add(AXES[i])

    def _clamp_target(self, q3: Sequence[float]) -> list[float]:
        out = []
        for i, (q, lo, hi) in enumerate(zip(q3, self.geometry.lower(), self.geometry.upper(), strict=True)):
            if q < lo - 1e-12 or q > hi + 1e-12:
                self._flag("limit", i)
            out.append(min(max(q, lo), hi))
        return out

    def _plan_move(self, target: list[float]) -> None:
        """Two constant-acceleration halves of length h that end at ``target`` at rest.

        From v1 = v0 + a1 h = -a2 h and d = v0 h + a1 h^2/2 + v1 h/2 follows a1 = (d - 1.5 v0 h) / h^2.
        """
        h = self.limits.relative_duration_s / 2.0
        plan = self._plan
        plan.target = target
        for i in range(3):
            d, v0 = target[i] - self.pos[i], self.vel[i]
            a1 = (d - 1.5 * v0 * h) / (h * h)
            v1 = v0 + a1 * h
            plan.acc[i], plan.acc2[i] = a1, -v1 / h
            if abs(v1) > self.limits.vel()[i] * (1 + 1e-9):
                self._flag("velocity", i)

    def _segment_left(self) -> float:
        """Time to the next change of acceleration; a remainder below _EPS counts as none (a
        1e-17 s segment would not advance ``elapsed_s`` in floating point and never end)."""
        plan = self._plan
        rem = math.inf
        if plan.mode == "accel":
            rem = plan.target[0] - plan.elapsed_s
        elif plan.mode == "relative":
            h = self.limits.relative_duration_s / 2.0
            rem = h - plan.elapsed_s if plan.elapsed_s < h - _EPS else 2 * h - plan.elapsed_s
        return rem if rem > _EPS else math.inf

    def _segment_acc(self) -> list[float]:
        plan = self._plan
        if plan.mode == "accel" and plan.elapsed_s < plan.target[0] - _EPS:
            return plan.acc
        if plan.mode == "relative":
            h = self.limits.relative_duration_s / 2.0
            if plan.elapsed_s < h - _EPS:
                return plan.acc
            if plan.elapsed_s < 2 * h - _EPS:
                return plan.acc2
        return [0.0, 0.0, 0.0]

    def _end_of_segment(self) -> None:
        plan = self._plan
        if plan.mode == "relative" and plan.elapsed_s >= self.limits.relative_duration_s - _EPS:
            # remove the round-off of the two halves: the move ends exactly on target, at rest
            self.pos = list(plan.target)
            self.vel = [0.0, 0.0, 0.0]
            plan.mode = "idle"

    def _integrate(self, acc: Sequence[float], h: float) -> None:
        """Constant acceleration for ``h`` seconds per axis (eqs 4.9-4.14), saturating at the limits."""
        lo, hi, vmax = self.geometry.lower(), self.geometry.upper(), self.limits.vel()
        for i in range(3):
            a, v0, q0 = acc[i], self.vel[i], self.pos[i]
            v1 = v0 + a * h
            if abs(v1) > vmax[i] * (1 + 1e-9) and a != 0.0:
                # accelerate up to the maximum velocity, then run at it
                vcap = math.copysign(vmax[i], v1)
                t1 = max((vcap - v0) / a, 0.0)
                q1 = q0 + v0 * t1 + 0.5 * a * t1 * t1 + vcap * (h - t1)
                v1 = vcap
                self._flag("velocity", i)
            else:
                q1 = q0 + v0 * h + 0.5 * a * h * h
            if q1 < lo[i] or q1 > hi[i]:
                q1 = min(max(q1, lo[i]), hi[i])
                v1 = 0.0
                self._flag("limit", i)
            self.pos[i], self.vel[i] = q1, v1

    def _at_target(self) -> bool:
        return all(abs(t - q) < 1e-9 for t, q in zip(self._plan.target, self.pos, strict=True))

    def _setpoint_substep(self, h: float) -> None:
        """Time-optimal tracking: brake so as to stop on target (v_des = sqrt(2 a |e|)), capped at v_max."""
        amax, vmax = self.limits.acc(), self.limits.vel()
        for i in range(3):
            e = self._plan.target[i] - self.pos[i]
            v = self.vel[i]
            if abs(e) < 1e-9 and abs(v) <= amax[i] * h:
                self.pos[i], self.vel[i] = self._plan.target[i], 0.0
                continue
            # the speed from which braking at a_max stops exactly after |e|, discretised for step h
            v_des = math.copysign(min(vmax[i], math.sqrt(2.0 * amax[i] * abs(e) + (0.5 * amax[i] * h) ** 2)
                                      - 0.5 * amax[i] * h), e)
            a = min(max((v_des - v) / h, -amax[i]), amax[i])
            v1 = v + a * h
            dq = 0.5 * (v + v1) * h
            if abs(dq) >= abs(e) and dq * e > 0:  # would overshoot: land on target
                self.pos[i], self.vel[i] = self._plan.target[i], 0.0
                continue
            self.pos[i] += dq
            self.vel[i] = v1


def _check3(where: str, values: Sequence[float], lo: float = -math.inf, hi: float = math.inf) -> list[float]:
    """Three finite floats in [lo, hi] or a ValueError naming the call and the bad value."""
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"ActuatorUnit.{where}: expected three numbers (slide, tilt, lift), "
                         f"got {values!r}") from exc
    if len(out) != 3:
        raise ValueError(f"ActuatorUnit.{where}: expected three values (slide, tilt, lift), got {len(out)}")
    for name, v in zip(AXES, out, strict=True):
        if not (math.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9):
            raise ValueError(f"ActuatorUnit.{where}: {name} = {v!r} is not a number in [{lo}, {hi}]")
    return [min(max(v, lo), hi) for v in out]
