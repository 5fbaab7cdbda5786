"""The compiled lag FMU of tests/resources/lag/: a valid FMI 2.0 co-simulation FMU, run by fmpy."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from resources.lag_fmu import build_lag_fmu

from cosim.errors import ParticipantError
from cosim.participants.fmu import FmuParticipant


def test_it_validates(lag_fmu):
    assert validate_fmu(str(lag_fmu)) == []


def test_builds_are_cached_and_rebuilt_when_asked_elsewhere(lag_fmu, tmp_path):
    stamp = lag_fmu.stat().st_mtime_ns
    assert build_lag_fmu(lag_fmu.parent) == lag_fmu
    assert lag_fmu.stat().st_mtime_ns == stamp  # not rebuilt
    fresh = build_lag_fmu(tmp_path)
    assert fresh != lag_fmu and fresh.stat().st_size > 1000


@pytest.mark.parametrize("dt", [0.01, 0.037])
def test_fmpy_step_response_is_exact(lag_fmu, dt):
    K, T = 2.0, 0.25  # gain, time constant [s]
    result = simulate_fmu(str(lag_fmu), stop_time=1.0, output_interval=dt,
                          start_values={"u": 1.0, "K": K, "T": T}, output=["y", "n_steps"])
    t = result["time"]
    assert np.max(np.abs(result["y"] - K * (1.0 - np.exp(-t / T)))) < 1e-12
    assert result["n_steps"][-1] == len(t) - 1


def test_initial_output_and_state_round_trip(lag_fmu):
    p = FmuParticipant("lag", lag_fmu)
    try:
        assert p.can_save_state
        p.setup(0.0, {"y0": 0.5, "T": 0.1})
        assert p.get_outputs() == {"y": 0.5, "n_steps": 0}
        for k in range(3):
            p.step(k * 0.05, 0.05)
        saved, y3 = p.save_state(), p.get_outputs()["y"]
        assert y3 == pytest.approx(0.5 * np.exp(-0.15 / 0.1), rel=1e-14)
        p.step(0.15, 0.05)
        p.load_state(saved)
        assert p.get_outputs() == {"y": y3, "n_steps": 3}
    finally:
        p.terminate()


def test_fail_at_makes_do_step_fail(lag_fmu):
    p = FmuParticipant("lag", lag_fmu)
    try:
        p.setup(0.0, {"fail_at": 0.2})
        p.step(0.0, 0.1)
        p.step(0.1, 0.1)
        with pytest.raises(ParticipantError) as info:
            p.step(0.2, 0.1)
        assert info.value.participant == "lag" and "DoStep" in info.value.call
    finally:
        p.terminate()
