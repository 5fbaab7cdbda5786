"""The grid task of 4.6.1: rewards, boundaries, target, truncation, seeded delay noise, over S7."""

from __future__ import annotations

import math
import struct

import pytest
import snap7
from plc.plc_support import GRID_YAML

from plc_emulator.errors import PlcConfigError
from plc_emulator.host import SoftPlc
from plc_emulator.programs.grid_task import MOVES, GridConfig, GridTask
from plc_emulator.programs.handshake import READ_BLOCK, WRITE_BLOCK


def _task(**kw: object) -> GridTask:
    task = GridTask(GridConfig(**kw), seed=3)
    task.reset()
    return task


def test_reward_is_minus_the_distance_ratio() -> None:
    task = _task(delay_probability=0.0)
    task.pos, task.target = [10, 20, 30], [14, 20, 33]  # distance 5
    task.initial_distance = 5.0
    r = task.step(0)  # +x: distance sqrt(9 + 9)
    assert r.reward == pytest.approx(-math.sqrt(18) / 5.0) and not r.done
    r = task.step(1)  # back: 5 / 5
    assert r.reward == pytest.approx(-1.0) and r.state == [10.0, 20.0, 30.0]


def test_leaving_the_grid_ends_with_minus_200() -> None:
    task = _task()
    task.pos = [0, 50, 50]
    r = task.step(1)  # -x out of the grid
    assert (r.reward, r.done, r.state[0]) == (-200.0, True, -1.0)
    with pytest.raises(ValueError, match="reset"):
        task.step(0)


def test_reaching_the_target_within_two_elements_gives_1000() -> None:
    task = _task()
    task.pos = [297, 152, 48]  # target (300, 150, 50): x is 3 away
    r = task.step(0)
    assert (r.reward, r.done) == (1000.0, True)


def test_episodes_are_truncated_at_max_steps() -> None:
    task = _task(max_steps=4)
    task.pos = [100, 100, 50]
    results = [task.step(i % 2) for i in range(4)]
    assert [r.truncated for r in results] == [False, False, False, True]


def test_delay_noise_is_seeded_and_repeats_the_previous_action() -> None:
    always = _task(delay_probability=1.0)
    always.pos = [100, 100, 50]
    always.step(2)  # the first executed action is the previous one (0 after a reset): +x
    assert always.pos == [101, 100, 50]
    seq = [GridTask(GridConfig(delay_probability=0.3), seed=9) for _ in range(2)]
    paths = []
    for task in seq:
        task.reset()
        paths.append([tuple(task.step(a % 6).state) for a in range(60) if not task.done])
    assert paths[0] == paths[1]
    moves = [
        tuple(b - a for a, b in zip(p, q, strict=True)) for p, q in zip(paths[0], paths[0][1:], strict=False)
    ]
    asked = [MOVES[a % 6] for a in range(1, len(moves) + 1)]
    delayed = sum(m != a for m, a in zip(moves, asked, strict=True))
    assert 5 <= delayed <= 30  # about 30 % of 59 steps


def test_bad_parameters_are_all_reported() -> None:
    with pytest.raises(PlcConfigError) as info:
        GridConfig.from_parameters({"target": [500, 0, 0], "delay_probability": 2, "colour": 1})
    assert len(info.value.problems) == 3


def test_lock_step_over_s7_two_round_trips_per_step(grid_plc: SoftPlc) -> None:
    host, port = grid_plc.s7_address
    client = snap7.Client()
    client.connect(host, 0, 1, port)
    try:
        seq = struct.unpack(">i", client.db_read(100, 0, 4))[0]

        def step(command: int, action: int, seed: int = 0) -> tuple:
            nonlocal seq
            seq += 1
            client.db_write(
                100,
                WRITE_BLOCK[0],
                bytearray(struct.pack(">iiiii6f", seq, 1, command, seed, action, *[0.0] * 6)),
            )
            data = client.db_read(100, *READ_BLOCK)
            state_seq, reward = struct.unpack_from(">if", data, 0)
            return state_seq, reward, bool(data[8] & 1), struct.unpack_from(">3f", data, 20)

        s0 = step(2, 0, seed=5)
        assert s0[0] == seq and not s0[2]
        s1 = step(1, 4)  # +z (or +x if delayed)
        assert s1[0] == seq
        assert sum(abs(b - a) for a, b in zip(s0[3], s1[3], strict=True)) == 1.0
        target = (308, 142, 56)  # the YAML's state_offset (8, -8, 6) shifts the reported positions
        d0, d1 = math.dist(s0[3], target), math.dist(s1[3], target)
        assert s1[1] == pytest.approx(-d1 / d0, rel=1e-6)
    finally:
        client.disconnect()


def test_the_plc_program_equals_the_python_task_step_for_step() -> None:
    """The grid task on the PLC (handshake, lock-step) and in plain Python: the same trace."""
    from plc_emulator.config import load_config
    from plc_emulator.runtime import PlcRuntime

    rt = PlcRuntime(load_config(GRID_YAML))
    rt.run()
    img = rt.image
    twin = GridTask(GridConfig(delay_probability=0.05, state_offset=(8.0, -8.0, 6.0)), seed=0)  # the YAML
    actions = [(i * 5 + i // 7) % 6 for i in range(300)]
    plc_trace, twin_trace = [], []
    for i, action in enumerate(actions):
        reset = i == 0 or twin.done
        img.write_external("rl.command", 2 if reset else 1)
        img.write_external("rl.action", action)
        img.write_external("rl.action_seq", i + 1)
        img.write_external("rl.advance", 1)
        plc_trace.append((img["rl.reward"], img["rl.done"], tuple(img["rl.state"][:3])))
        if reset:
            twin_trace.append((0.0, False, tuple(float(v) for v in twin.reset())))
        else:
            r = twin.step(action)
            twin_trace.append((r.reward, r.done or r.truncated, tuple(r.state)))
    assert [(pytest.approx(r), d, s) for r, d, s in plc_trace] == twin_trace  # REAL rewards: float32


def test_a_move_time_delays_the_report_by_whole_scans() -> None:
    from plc_emulator.config import load_config
    from plc_emulator.runtime import PlcRuntime

    config = load_config(GRID_YAML)
    config.parameters["move_time_s"] = 0.010  # 10 scans of 1 ms
    rt = PlcRuntime(config)
    rt.run()
    img = rt.image
    img.write_external("rl.command", 2)
    img.write_external("rl.action_seq", 1)
    img.write_external("rl.advance", 1)
    assert img["rl.state_seq"] == 1  # a reset is answered at once
    img.write_external("rl.command", 1)
    img.write_external("rl.action_seq", 2)
    img.write_external("rl.advance", 9)
    assert img["rl.state_seq"] == 1 and img["rl.step"] == 0  # 9 ms: still moving
    img.write_external("rl.advance", 1)
    assert img["rl.state_seq"] == 2 and img["rl.step"] == 1
