"""The actuator kinematics against hand-computed trajectories (reference 4.4.1, 4.5.1, Table 4.1)."""

from __future__ import annotations

import math

import pytest

from fmu.actuator import ActuatorUnit, Geometry, Limits

SLIDE, TILT, LIFT = 0, 1, 2


def unit_at(axes=(1.0, 0.0, 0.2), unit=1) -> ActuatorUnit:
    return ActuatorUnit(unit=unit, initial_axes=axes)


def test_forward_kinematics_eqs_4_16_to_4_18():
    g = Geometry()
    # upright, no stroke: P_z = l_end + l_cylinder + h_joint = 0.150 + 0.966 + 0.350
    assert g.forward((0.7, 0.0, 0.0)) == pytest.approx((0.7, 0.0, 1.466), abs=1e-12)
    # tilted 20 deg at full stroke: l = 1.666 m
    phi = math.radians(20)
    x, y, z = g.forward((0.0, phi, 0.55))
    assert y == pytest.approx(1.666 * 0.3420201433, rel=1e-9)
    assert z == pytest.approx(1.666 * 0.9396926208 + 0.35, rel=1e-9)
    # a shifted origin moves P_z only
    assert Geometry(z_origin_m=0.2).forward((0.0, phi, 0.55))[2] == pytest.approx(z - 0.2)


def test_inverse_is_the_inverse_and_reachability():
    g = Geometry(z_origin_m=0.3)
    for axes in [(0.5, 0.1, 0.3), (3.0, -0.3, 0.05), (1.2, 0.0, 0.55)]:
        assert g.inverse(g.forward(axes)) == pytest.approx(axes, abs=1e-12)
    assert g.reachable(g.forward((1.0, 0.2, 0.3)))
    assert not g.reachable(g.forward((1.0, 0.2, 0.3))[:2] + (3.0,))  # far above full stroke
    assert not g.reachable((4.0, 0.0, 1.3))  # beyond the slide's front end
    g2 = Geometry().with_origin_at((0.6, -0.1, 1.25), stroke_m=0.1)
    assert g2.inverse((0.6, -0.1, 1.25))[2] == pytest.approx(0.1, abs=1e-12)


def test_mode_a_acceleration_steps_hand_computed():
    u = unit_at()
    u.command_accelerations((1, 0, 0))
    u.step(0.2)  # v = a t = 0.2 m/s, dx = a t^2 / 2 = 0.02 m
    assert u.pos[SLIDE] == pytest.approx(1.02, abs=1e-12)
    assert u.vel[SLIDE] == pytest.approx(0.2, abs=1e-12)
    u.command_accelerations((1, 0, 0))
    u.step(0.2)  # dx = v0 t + a t^2 / 2 = 0.04 + 0.02
    assert u.pos[SLIDE] == pytest.approx(1.08, abs=1e-12)
    u.command_accelerations((0, 0, 0))
    u.step(0.2)  # coast at 0.4 m/s
    assert u.pos[SLIDE] == pytest.approx(1.16, abs=1e-12)
    u.command_accelerations((-1, -1, 1))
    u.step(0.2)
    assert u.vel == pytest.approx([0.2, -0.9 * 0.2, 0.5 * 0.2], abs=1e-12)
    assert u.pos[TILT] == pytest.approx(-0.5 * 0.9 * 0.04, abs=1e-12)
    assert not u.flags.any


def test_mode_a_hold_ends_after_0_2_s_even_with_long_dt():
    u = unit_at()
    u.command_accelerations((0, 0, 1))
    u.step(1.0)  # 0.2 s at 0.5 m/s^2, then 0.8 s coasting at 0.1 m/s
    assert u.vel[LIFT] == pytest.approx(0.1, abs=1e-12)
    assert u.pos[LIFT] == pytest.approx(0.2 + 0.01 + 0.08, abs=1e-12)


def test_any_dt_gives_the_same_trajectory():
    a, b = unit_at(), unit_at()
    for cmd in [(1, -1, 1), (1, 1, 0), (0, 1, -1)]:
        a.command_accelerations(cmd)
        a.step(0.2)
        b.command_accelerations(cmd)
        for _ in range(7):
            b.step(0.2 / 7)
    assert b.pos == pytest.approx(a.pos, abs=1e-12)
    assert b.vel == pytest.approx(a.vel, abs=1e-12)


def test_velocity_violation_saturates_and_flags():
    u = unit_at(axes=(1.0, 0.0, 0.0))
    for _ in range(3):
        u.command_accelerations((0, 0, 1))
        u.step(0.2)
    assert u.vel[LIFT] == pytest.approx(0.3) and not u.flags.velocity
    u.command_accelerations((0, 0, 1))
    u.step(0.2)  # reaches 0.36 m/s after 0.12 s, then runs at it
    assert u.flags.velocity and u.flags.axes == {"lift"}
    assert u.vel[LIFT] == pytest.approx(0.36)
    assert u.pos[LIFT] == pytest.approx(0.09 + 0.3 * 0.12 + 0.25 * 0.12**2 + 0.36 * 0.08, abs=1e-12)


def test_limit_violation_stops_at_the_end_and_flags():
    u = unit_at(axes=(3.45, 0.3, 0.2))
    u.command_accelerations((1, 1, 0))
    u.step(0.2)  # slide: 3.45 + 0.02 stays inside; tilt 0.3 + 0.018 = 0.318 stays inside (0.349)
    assert not u.flags.limit
    for _ in range(3):
        u.command_accelerations((1, 0, 0))
        u.step(0.2)
    assert u.flags.limit and "slide" in u.flags.axes
    assert u.pos[SLIDE] == pytest.approx(3.5) and u.vel[SLIDE] == 0.0


def test_mode_b_relative_move_unit_1_and_2():
    for unit, rng in [(1, (0.0625, 0.03125, 0.009375)), (2, (0.125, 0.05625, 0.01875))]:
        u = unit_at(unit=unit)
        start = list(u.pos)
        u.command_relative((1.0, -1.0, 0.5))
        u.step(0.25)  # half way in time is half way in distance, at the peak speed
        assert u.pos[SLIDE] - start[SLIDE] == pytest.approx(rng[0] / 2, abs=1e-12)
        assert u.vel[SLIDE] == pytest.approx(2 * rng[0] / 0.5, abs=1e-12)  # a h with a = d / h^2
        u.step(0.25)
        moved = [p - s for p, s in zip(u.pos, start, strict=True)]
        assert moved == pytest.approx([rng[0], -rng[1], 0.5 * rng[2]], abs=1e-12)
        assert u.vel == [0.0, 0.0, 0.0] and u.at_rest and not u.flags.any


def test_mode_b_quarter_time_position_is_quadratic():
    u = unit_at()
    u.command_relative((1.0, 0.0, 0.0))
    u.step(0.125)  # a = 0.0625 / 0.25^2 = 1 m/s^2: dx = 0.5 * 1 * 0.125^2
    assert u.pos[SLIDE] == pytest.approx(1.0 + 0.0078125, abs=1e-12)
    for _ in range(10):
        u.step(0.0375)
    assert u.pos[SLIDE] == pytest.approx(1.0625, abs=1e-12)


def test_mode_b_beyond_the_end_is_shortened_and_flagged():
    u = unit_at(axes=(3.48, 0.0, 0.545))
    u.command_relative((1.0, 0.0, 1.0))
    assert u.flags.limit and u.flags.axes == {"slide", "lift"}
    u.step(0.5)
    assert u.pos[SLIDE] == pytest.approx(3.5) and u.pos[LIFT] == pytest.approx(0.55)


def test_mode_b_from_a_moving_start_still_ends_at_rest_on_target():
    u = unit_at()
    u.command_accelerations((1, 0, 0))
    u.step(0.2)  # 0.2 m/s
    x0 = u.pos[SLIDE]
    u.command_relative((0.5, 0.0, 0.0))
    u.step(0.5)
    assert u.pos[SLIDE] == pytest.approx(x0 + 0.03125, abs=1e-12) and u.vel[SLIDE] == 0.0


def test_mode_c_setpoint_trapezoid_and_triangle_times():
    u = unit_at(axes=(0.5, 0.0, 0.1))
    target = list(u.effector_position())
    target[0] = 2.5  # 2 m: 1 s accelerating (0.5 m), 1 s at 1 m/s, 1 s braking: 3 s in all
    u.command_setpoint(target)
    u.step(1.5)
    assert u.pos[SLIDE] == pytest.approx(1.5, abs=2e-3)
    assert u.vel[SLIDE] == pytest.approx(1.0, abs=1e-6)
    u.step(1.4)
    assert u.pos[SLIDE] < 2.5 - 1e-3
    u.step(0.12)
    assert u.pos[SLIDE] == pytest.approx(2.5, abs=1e-9) and u.at_rest
    # lift 0.1 m, triangle profile: 2 sqrt(d / a) = 0.894 s
    v = unit_at(axes=(1.0, 0.0, 0.1))
    v.command_axes_setpoint((1.0, 0.0, 0.2))
    v.step(0.85)
    assert v.pos[LIFT] < 0.2 - 1e-4
    v.step(0.07)
    assert v.pos[LIFT] == pytest.approx(0.2, abs=1e-9)
    assert not v.flags.any


def test_mode_c_setpoint_respects_velocity_limit_throughout():
    u = unit_at(axes=(0.2, -0.3, 0.0))
    u.command_axes_setpoint((3.2, 0.3, 0.5))
    peak = [0.0, 0.0, 0.0]
    for _ in range(500):
        u.step(0.01)
        peak = [max(p, abs(v)) for p, v in zip(peak, u.vel, strict=True)]
    assert peak == pytest.approx([1.0, 0.36, 0.36], rel=1e-6)
    assert u.pos == pytest.approx([3.2, 0.3, 0.5], abs=1e-9)
    assert not u.flags.any


def test_unreachable_setpoint_flags_limit():
    u = unit_at()
    u.command_setpoint((1.0, 0.0, 5.0))
    assert u.flags.limit and "lift" in u.flags.axes


def test_effector_velocity_matches_finite_differences():
    u = unit_at(axes=(1.0, 0.1, 0.3))
    u.command_accelerations((1, 1, 1))
    u.step(0.1)
    p0, v = u.effector_position(), u.effector_velocity()
    u.stop()
    h = 1e-6
    u.step(h)
    p1 = u.effector_position()
    assert [(b - a) / h for a, b in zip(p0, p1, strict=True)] == pytest.approx(v, rel=1e-4)


def test_state_round_trip_continues_identically():
    u = unit_at()
    u.command_relative((0.3, -0.2, 0.9))
    u.step(0.1)
    saved = u.get_state()
    u.step(0.4)
    end = list(u.pos)
    w = unit_at()
    w.set_state(saved)
    w.step(0.4)
    assert w.pos == pytest.approx(end, abs=1e-15)


def test_bad_input_names_the_call_and_the_value():
    with pytest.raises(ValueError, match="initial position out of range.*lift"):
        ActuatorUnit(initial_axes=(1.0, 0.0, 0.7))
    u = unit_at()
    with pytest.raises(ValueError, match="command_relative: expected three"):
        u.command_relative((0.1, 0.2))
    with pytest.raises(ValueError, match="tilt = nan"):
        u.command_accelerations((0, float("nan"), 0))
    with pytest.raises(ValueError, match="unit must be 1 or 2"):
        Limits.for_unit(3)


def test_long_random_command_sequences_always_finish_and_stay_in_range():
    """Regression: a hold time ending 1e-17 s after the step once made step() loop for ever."""
    import random

    rng = random.Random(0)
    g = Geometry()
    bounds = list(zip(g.lower(), g.upper(), strict=True))
    for mode in ("accel", "relative", "setpoint"):
        u = unit_at()
        for _ in range(300):
            if mode == "accel":
                u.command_accelerations([rng.choice((-1, 0, 1)) for _ in range(3)])
            elif mode == "relative":
                u.command_relative([rng.uniform(-1, 1) for _ in range(3)])
            else:
                u.command_axes_setpoint([rng.uniform(lo, hi) for lo, hi in bounds])
            for dt in (0.2, 0.1 / 3, 0.05, 0.0001):
                u.step(dt)
            assert all(lo - 1e-12 <= q <= hi + 1e-12 for q, (lo, hi) in zip(u.pos, bounds, strict=True))
            assert all(abs(v) <= vm * (1 + 1e-9) for v, vm in zip(u.vel, Limits().vel(), strict=True))
