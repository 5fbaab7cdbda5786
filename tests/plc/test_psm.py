"""The PSM program: trapezoidal ramps within Table 4.1, software limits, E-stop, modes, RL handshake."""

from __future__ import annotations

import math

import pytest

from plc_emulator.programs.psm import DEFAULT_LIMITS, FAULT_ESTOP, FAULT_SOFT_LIMIT, AxisLimits, ramp_step
from plc_emulator.runtime import PlcRuntime

DT = 1e-3  # s, the PSM's cycle time in psm.yaml


def _move_time(distance: float, lim: AxisLimits) -> float:
    """Analytic time of a rest-to-rest move with limited acceleration and velocity."""
    if distance <= lim.v_max**2 / lim.a_max:
        return 2.0 * math.sqrt(distance / lim.a_max)
    return distance / lim.v_max + lim.v_max / lim.a_max


@pytest.mark.parametrize("axis", ["slide", "tilt", "lift"])
@pytest.mark.parametrize("distance", [0.002, 0.1, 0.3])
def test_ramp_meets_the_analytic_move_time_within_the_limits(axis: str, distance: float) -> None:
    lim = DEFAULT_LIMITS[axis]
    pos, vel, t, peak_v, peak_a, top = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    while not (pos == distance and vel == 0.0):
        new_pos, new_vel = ramp_step(pos, vel, distance, lim, DT)
        peak_a = max(peak_a, abs(new_vel - vel) / DT)
        pos, vel, t = new_pos, new_vel, t + DT
        peak_v, top = max(peak_v, abs(vel)), max(top, pos)
        assert t < 10.0
    assert peak_a <= lim.a_max * (1 + 1e-9)
    assert peak_v <= lim.v_max * (1 + 1e-12)
    assert top <= distance + 1e-12  # no overshoot
    assert _move_time(distance, lim) - DT <= t <= _move_time(distance, lim) + 3 * DT


def _run_until_still(rt: PlcRuntime, unit: int = 1, limit_s: float = 10.0) -> float:
    img, t = rt.image, 0.0
    rt.advance(1)
    while img[f"unit{unit}.status"] & 0b100:  # moving
        rt.advance(10)
        t += 10 * DT
        assert t < limit_s
    return t


def test_manual_move_on_all_three_axes_within_table_4_1(psm: PlcRuntime) -> None:
    img = psm.image
    img.write_external("unit1.slide_sp", 1.5)  # from 0.5 m: 1 m
    img.write_external("unit1.tilt_sp", 0.2)  # rad
    img.write_external("unit1.lift_sp", 0.4)  # from 0.1 m
    peaks = {"slide": 0.0, "tilt": 0.0, "lift": 0.0}
    for _ in range(3000):
        psm.advance(1)
        for axis in peaks:
            peaks[axis] = max(peaks[axis], abs(img[f"unit1.{axis}_vel"]))
    assert img["unit1.slide_cmd"] == pytest.approx(1.5, abs=1e-6)
    assert img["unit1.tilt_cmd"] == pytest.approx(0.2, abs=1e-6)
    assert img["unit1.lift_cmd"] == pytest.approx(0.4, abs=1e-6)
    assert peaks["slide"] == pytest.approx(1.0, abs=1e-3)  # 1 m at 1 m/s^2 just reaches 1,000 mm/s
    assert peaks["tilt"] == pytest.approx(0.36, rel=1e-3)  # 0.2 rad at 0.9 rad/s^2 cruises at 0.36 rad/s
    assert peaks["lift"] == pytest.approx(0.36, rel=1e-3)
    assert img["unit1.status"] & 0b1000 and img["unit1.fault"] == 0  # in position, no fault
    assert img["unit2.slide_cmd"] == pytest.approx(2.5)  # the other unit did not move


def test_software_limit_switches_stop_at_the_limit_and_latch_a_fault(psm: PlcRuntime) -> None:
    img = psm.image
    img.write_external("unit1.lift_sp", 0.9)  # beyond 0.55 m
    img.write_external("unit1.tilt_sp", -1.0)  # beyond -20 deg
    _run_until_still(psm)
    assert img["unit1.lift_cmd"] == pytest.approx(0.55, abs=1e-6)
    assert img["unit1.tilt_cmd"] == pytest.approx(-math.radians(20), abs=1e-6)
    assert img["unit1.fault"] == FAULT_SOFT_LIMIT["lift"] | FAULT_SOFT_LIMIT["tilt"]
    img.write_external("unit1.lift_sp", 0.3)
    img.write_external("unit1.tilt_sp", 0.0)
    img.write_external("unit1.reset", True)
    _run_until_still(psm)
    assert img["unit1.fault"] == 0 and img["unit1.lift_cmd"] == pytest.approx(0.3, abs=1e-6)


def test_estop_brakes_every_axis_within_the_ramp_limits(psm: PlcRuntime) -> None:
    img = psm.image
    lim = DEFAULT_LIMITS["slide"]
    img.write_external("unit1.slide_sp", 3.4)
    img.write_external("unit2.slide_sp", 0.3)
    psm.advance(700)  # both at 0.7 m/s, accelerating
    v0, x0 = img["unit1.slide_vel"], img["unit1.slide_cmd"]
    v0b, x0b = img["unit2.slide_vel"], img["unit2.slide_cmd"]
    assert v0 == pytest.approx(0.7, abs=2e-3) and v0b == pytest.approx(-0.7, abs=2e-3)
    img.write_external("estop_ok", False)
    cycles = 0
    while img["unit1.slide_vel"] != 0.0 or img["unit2.slide_vel"] != 0.0:
        psm.advance(1)
        cycles += 1
        assert cycles < 2000
    assert cycles * DT <= v0 / lim.a_max + 2 * DT
    assert abs(img["unit1.slide_cmd"] - x0) <= v0**2 / (2 * lim.a_max) + v0 * DT
    assert abs(img["unit2.slide_cmd"] - x0b) <= v0b**2 / (2 * lim.a_max) + abs(v0b) * DT
    assert img["unit1.fault"] & FAULT_ESTOP and img["unit1.status"] & 0b1_0000
    stopped_at = img["unit1.slide_cmd"]
    img.write_external("estop_ok", True)
    psm.advance(200)
    assert img["unit1.slide_cmd"] == stopped_at  # latched until reset
    img.write_external("unit1.reset", True)
    psm.advance(200)
    assert img["unit1.fault"] == 0 and img["unit1.slide_cmd"] > stopped_at  # moves on after the reset


def test_auto_mode_follows_the_rl_handshake(psm: PlcRuntime) -> None:
    img = psm.image
    img.write_external("unit1.auto", True)
    img.write_external("parcel_valid", True)
    img.write_external("parcel_x", 1.0)

    def request(seq: int, command: int, vec: list[float], k: int) -> None:
        img.write_external("rl.command", command)
        img.write_external("rl.action_vec", vec)
        img.write_external("rl.action_seq", seq)
        img.write_external("rl.advance", k)

    request(1, 2, [0.0] * 6, 1)  # reset
    assert img["rl.state_seq"] == 1 and img["rl.episode"] == 1 and not img["rl.safe"]
    request(2, 1, [0.55, 0.0, 0.12, 0, 0, 0], 100)  # reachable in 0.45 s and 0.40 s
    assert img["rl.state_seq"] == 1  # still executing: rl_step_s is 0.5 s
    img.write_external("parcel_x", 1.25)
    img.write_external("rl.advance", 400)
    assert img["rl.state_seq"] == 2
    assert img["rl.reward"] == pytest.approx(0.25)  # parcel progress in x (m)
    state = img["rl.state"][: img["rl.state_len"]]
    assert len(state) == 8 and state[6] == pytest.approx(1.25)
    assert state[0] == pytest.approx(0.55, abs=1e-6) and state[2] == pytest.approx(0.12, abs=1e-6)
    assert state[3] == pytest.approx(2.5)  # unit 2 is in manual mode and did not move
    img.write_external("parcel_x", 3.2)  # beyond parcel_goal_x_m: the episode ends
    request(3, 1, [1.0, 0.0, 0.3, 0, 0, 0], 500)
    assert img["rl.done"] and not img["rl.safe"]  # over, but the unit still moves toward its target
    psm.advance(1500)
    assert img["rl.safe"]  # over and at rest: policy updates are allowed now


def test_the_profile_follows_the_analytic_trajectory() -> None:
    """A 0.4 m lift move (a = 0.5 m/s^2, v = 0.36 m/s): accelerate, cruise, brake, scan by scan."""
    lim = DEFAULT_LIMITS["lift"]
    d, a, v = 0.4, lim.a_max, lim.v_max
    t1 = v / a  # end of acceleration, 0.72 s
    t2 = d / v  # start of braking, 1.111 s
    total = t1 + t2

    def exact(t: float) -> float:
        if t < t1:
            return 0.5 * a * t * t
        if t < t2:
            return 0.5 * a * t1 * t1 + v * (t - t1)
        tau = min(t, total) - t2
        return 0.5 * a * t1 * t1 + v * (t2 - t1) + v * tau - 0.5 * a * tau * tau

    pos, vel, worst = 0.0, 0.0, 0.0
    for i in range(1, round(total / DT) + 20):
        pos, vel = ramp_step(pos, vel, d, lim, DT)
        worst = max(worst, abs(pos - exact(i * DT)))
    assert worst <= v * DT  # within one scan of travel of the continuous profile
    assert (pos, vel) == (d, 0.0)


def test_a_setpoint_exactly_at_the_limit_is_no_fault(psm: PlcRuntime) -> None:
    """0.55 m as a REAL is 0.55000001: that rounding must not latch the soft-limit fault."""
    img = psm.image
    img.write_external("unit1.lift_sp", 0.55)
    img.write_external("unit1.tilt_sp", math.radians(20.0))
    _run_until_still(psm)
    assert img["unit1.fault"] == 0
    assert img["unit1.lift_cmd"] == pytest.approx(0.55, abs=1e-6)
