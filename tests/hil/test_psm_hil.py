"""HIL checks of the PSM program in real time: axis ramps, limit switches, E-stop, handshake timing.

Run against a real controller with ``COSIM_PLC_S7=HOST:PORT pytest tests/hil`` (README). The
tolerances allow a soft real-time PLC on a shared machine: a few ms of jitter per sample.
"""

from __future__ import annotations

import math
import os
import time

import pytest
from hil.hil_support import TagClient

A_SLIDE, V_SLIDE = 1.0, 1.0  # m/s^2, m/s (Table 4.1)
JITTER_S = 0.05  # allowance for scheduling on the test machine (s)


def _sample(psm: TagClient, names: list[str], duration_s: float) -> list[tuple[float, ...]]:
    t0, out = time.perf_counter(), []
    while (t := time.perf_counter() - t0) < duration_s:
        out.append((t, *(float(psm.read(n)) for n in names)))
        time.sleep(0.003)
    return out


def test_slide_ramp_in_real_time(psm: TagClient) -> None:
    x0 = float(psm.read("unit1.slide_cmd"))
    target = x0 + 0.1 if x0 < 3.0 else x0 - 0.1
    psm.write("unit1.slide_sp", target)
    t_move = 2.0 * math.sqrt(0.1 / A_SLIDE)  # 0.632 s: a triangle profile
    samples = _sample(psm, ["unit1.slide_cmd", "unit1.slide_vel"], t_move + 0.3)
    assert max(abs(s[2]) for s in samples) <= V_SLIDE * 1.001
    assert max(abs(s[2]) for s in samples) == pytest.approx(math.sqrt(0.1 * A_SLIDE), rel=0.05)
    assert float(psm.read("unit1.slide_cmd")) == pytest.approx(target, abs=1e-5)
    arrived = next(t for t, x, v in samples if abs(x - target) < 1e-5 and v == 0.0)
    assert t_move - JITTER_S <= arrived <= t_move + 2 * JITTER_S
    half = min(samples, key=lambda s: abs(s[0] - t_move / 2))
    # half way at half the move time, give or take the peak speed times the sampling jitter
    assert abs(half[1] - (x0 + target) / 2) <= math.sqrt(0.1 * A_SLIDE) * JITTER_S


def test_software_limit_switch(psm: TagClient) -> None:
    psm.write("unit1.tilt_sp", -1.0)  # beyond -20 deg
    psm.wait_for(lambda: psm.read("unit1.fault") & 0b100, 0.5)  # the tilt soft-limit bit
    samples = _sample(psm, ["unit1.tilt_cmd"], 0.3)
    assert min(s[1] for s in samples) >= -math.radians(20.0) - 1e-6
    assert samples[-1][1] < samples[0][1]  # it moves toward the limit


def test_estop_stops_the_axis_within_the_ramp(psm: TagClient) -> None:
    x0 = float(psm.read("unit1.slide_cmd"))
    psm.write("unit1.slide_sp", 3.4 if x0 < 1.75 else 0.1)
    time.sleep(0.3)
    psm.write("estop_ok", False)
    t_estop = time.perf_counter()
    v0, x_at = float(psm.read("unit1.slide_vel")), float(psm.read("unit1.slide_cmd"))
    assert abs(v0) > 0.15  # it was moving
    psm.wait_for(lambda: psm.read("unit1.slide_vel") == 0.0, 2.0)
    stop_s = time.perf_counter() - t_estop
    x_stop = float(psm.read("unit1.slide_cmd"))
    assert stop_s <= abs(v0) / A_SLIDE + JITTER_S
    assert abs(x_stop - x_at) <= v0**2 / (2 * A_SLIDE) + abs(v0) * JITTER_S
    assert psm.read("unit1.fault") & 1 and psm.read("unit1.status") & 0b1_0000
    time.sleep(0.1)
    assert float(psm.read("unit1.slide_cmd")) == x_stop  # stays stopped while the E-stop is active


def test_handshake_timing(psm: TagClient) -> None:
    psm.write("unit1.auto", True)
    seq = int(psm.read("rl.action_seq"))
    psm.write("rl.command", 2)  # reset: answered within a few scans
    psm.write("rl.action_seq", seq + 1)
    reset_s = psm.wait_for(lambda: psm.read("rl.state_seq") == seq + 1, 1.0)
    assert reset_s <= JITTER_S
    here = [float(psm.read(f"unit1.{a}_cmd")) for a in ("slide", "tilt", "lift")]
    psm.write("rl.action_vec", [*here, 0.0, 0.0, 0.0])
    psm.write("rl.command", 1)
    psm.write("rl.action_seq", seq + 2)
    step_s = psm.wait_for(lambda: psm.read("rl.state_seq") == seq + 2, 2.0)
    assert 0.5 - JITTER_S <= step_s <= 0.5 + 2 * JITTER_S  # rl_step_s of psm.yaml
    assert psm.read("rl.step") == 1 and psm.read("rl.state_len") == 8


def test_handshake_over_opcua(opcua_endpoint: str) -> None:
    """The agent's side of the handshake through OPC UA variables, in real time."""
    from asyncua import sync, ua

    client = sync.Client(opcua_endpoint, timeout=4)
    user = os.environ.get("COSIM_PLC_OPCUA_USER")
    if user:
        client.set_user(user)
        client.set_password(os.environ.get("COSIM_PLC_OPCUA_PASSWORD", ""))
    client.connect()
    try:
        ns = client.get_namespace_index("urn:dem-cosim:plc:psm")
        node = lambda name: client.get_node(ua.NodeId(name, ns))  # noqa: E731
        seq = int(node("rl.action_seq").read_value())
        node("rl.command").write_value(ua.Variant(2, ua.VariantType.Int32))
        t0 = time.perf_counter()
        node("rl.action_seq").write_value(ua.Variant(seq + 1, ua.VariantType.Int32))
        while node("rl.state_seq").read_value() != seq + 1:
            assert time.perf_counter() - t0 < 1.0, "the PLC did not answer the reset"
            time.sleep(0.002)
        assert time.perf_counter() - t0 <= JITTER_S
        assert node("rl.done").read_value() is False and node("rl.state_len").read_value() == 8
    finally:
        client.disconnect()
