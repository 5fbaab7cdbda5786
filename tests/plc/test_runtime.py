"""Scan cycle: lock-step, cycle monitoring, RUN/STOP, retentive memory, the wall clock."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from plc.plc_support import GRID_YAML, counter_runtime

from plc_emulator.config import load_config
from plc_emulator.errors import PlcError
from plc_emulator.runtime import CpuState, DiagCode, PlcRuntime


def test_lock_step_runs_exactly_k_scans_and_nothing_in_between(counter: PlcRuntime) -> None:
    counter.image.write_external("inp", 1.5)
    assert counter.advance(7) == 7
    assert counter.image["count"] == 7 and counter.image["out"] == 3.0
    assert counter.image["sys.time_s"] == pytest.approx(0.007)
    time.sleep(0.05)  # virtual time: no scans run on their own
    assert counter.cycle_count == 7
    assert counter.advance(0) == 7


def test_advance_is_refused_in_stop_and_on_the_wall_clock() -> None:
    rt = counter_runtime()
    with pytest.raises(PlcError, match=r"CPU is in STOP.*start it"):
        rt.advance(1)
    rt_wall = counter_runtime(clock="realtime")
    rt_wall.run()
    with pytest.raises(PlcError, match="clock: realtime"):
        rt_wall.advance(1)


def test_writing_sys_advance_runs_the_scans(counter: PlcRuntime) -> None:
    counter.image.write_external("sys.advance", 5)
    assert counter.cycle_count == 5 and counter.image["sys.cycle_count"] == 5
    assert counter.image["sys.advance"] == 0  # consumed


def test_an_overrun_is_counted_and_the_watchdog_stops_the_cpu(counter: PlcRuntime) -> None:
    counter.advance(3)
    assert counter.overruns == 0
    counter.image["sleep_ms"] = 3.0  # 3 ms > 1 ms cycle, < 50 ms watchdog
    counter.advance(2)
    assert counter.overruns == 2 and counter.image["sys.overruns"] == 2
    assert counter.state is CpuState.RUN
    counter.image["sleep_ms"] = 80.0  # beyond the watchdog
    counter.advance(5)
    assert counter.state is CpuState.STOP
    assert counter.cycle_count == 6  # the scan that overran completed; no further scans ran
    assert counter.image["sys.cpu_state"] == 0 and counter.image["sys.diag_code"] == DiagCode.WATCHDOG
    assert "watchdog 50.000 ms" in counter.last_diagnostic()


def test_a_program_exception_stops_the_cpu_with_a_diagnostic(counter: PlcRuntime) -> None:
    counter.image["fail"] = True
    counter.advance(3)
    assert counter.state is CpuState.STOP and counter.diag_code is DiagCode.PROGRAM_ERROR
    assert "ZeroDivisionError" in counter.last_diagnostic()


def test_warm_restart_keeps_retentive_memory_only(counter: PlcRuntime) -> None:
    img = counter.image
    img["keep"], img["scratch"] = 9.5, 99
    counter.advance(4)
    counter.stop()
    counter.run()
    assert img["keep"] == 9.5  # retain: true
    assert img["scratch"] == 7 and img["count"] == 0  # back to their initial values
    assert counter.cycle_count == 0


def test_retentive_memory_survives_the_process(tmp_path: Path) -> None:
    rt = counter_runtime(retain_file="retain.json")
    rt.config.retain_file = tmp_path / "retain.json"
    rt.run()
    rt.image["keep"], rt.image["scratch"] = -3.5, 42
    rt.close()
    again = counter_runtime()
    again.config.retain_file = tmp_path / "retain.json"
    again._restore_retain()
    again.run()
    assert again.image["keep"] == -3.5 and again.image["scratch"] == 7


def test_sys_command_runs_and_stops() -> None:
    rt = counter_runtime()
    rt.image.write_external("sys.command", 1)
    assert rt.state is CpuState.RUN and rt.image["sys.cpu_state"] == 1
    rt.image.write_external("sys.command", 2)
    assert rt.state is CpuState.STOP and rt.diag_code is DiagCode.STOP_REQUEST


def test_two_lock_step_runs_give_identical_traces() -> None:
    def trace() -> list[tuple]:
        rt = PlcRuntime(load_config(GRID_YAML))
        rt.run()
        img, out = rt.image, []
        for i in range(400):
            img.write_external("rl.command", 2 if i % 100 == 0 else 1)
            img.write_external("rl.action", (i * 7) % 6)
            img.write_external("rl.action_seq", i + 1)
            img.write_external("rl.advance", 1)
            out.append((img["rl.state_seq"], img["rl.reward"], img["rl.done"], tuple(img["rl.state"][:3])))
        return out

    first, second = trace(), trace()
    assert first == second
    assert len({s[3] for s in first}) > 50  # the trace moves; it is not trivially equal


def test_the_wall_clock_scans_at_the_cycle_time() -> None:
    rt = counter_runtime(clock="realtime", cycle_time_s=0.002)
    rt.run()
    rt.start_realtime()
    time.sleep(0.5)
    rt.close()
    # 250 periods in 0.5 s; the shared 2-core machine may drop some (counted as overruns).
    assert 150 <= rt.cycle_count <= 260
    assert rt.cycle_count + rt.overruns >= 150
    assert rt.image["sys.time_s"] == pytest.approx(rt.cycle_count * 0.002, rel=0.5)


def test_snapshots_return_the_whole_cpu_including_the_program() -> None:
    rt = PlcRuntime(load_config(GRID_YAML))
    rt.run()
    img = rt.image

    def steps(first_seq: int, n: int) -> list[tuple]:
        out = []
        for i in range(n):
            img.write_external("rl.command", 2 if (first_seq + i) % 40 == 0 else 1)
            img.write_external("rl.action", (first_seq + i) % 6)
            img.write_external("rl.action_seq", first_seq + i)
            img.write_external("rl.advance", 1)
            out.append((rt.cycle_count, img["rl.reward"], tuple(img["rl.state"][:3])))
        return out

    steps(0, 50)
    img.write_external("sys.snapshot_slot", 7)
    img.write_external("sys.command", 5)  # save
    after = steps(50, 60)  # crosses an episode reset: the random stream is part of the snapshot
    img.write_external("sys.command", 6)  # restore slot 7
    assert rt.cycle_count == 50 and img["sys.cycle_count"] == 50
    assert steps(50, 60) == after
    img.write_external("sys.snapshot_slot", 8)
    img.write_external("sys.command", 6)  # an empty slot: refused, nothing changes
    assert rt.cycle_count == 110 and "snapshot slot 8 is empty" in rt.last_diagnostic()
