"""The single-actuation agent through the PSM PLC's handshake, with the actuator FMU and the parcel model.

agent --DB100 (S7)--> soft-PLC psm.py --unit1.*_cmd--> actuator FMU --P--> parcel model --camera--> PLC
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.envs.psm_plc import PsmPlcCoSim
from agents.policy import load_policy

TILT_MAX = math.radians(20.0)  # rad: the PLC's software limit (psm.yaml: 0.349066)


@pytest.fixture(scope="module")
def cosim():
    sim = PsmPlcCoSim(seed=1)
    yield sim
    sim.close()


def _within_limits(axes: np.ndarray) -> bool:
    lo = np.array([0.0, -TILT_MAX - 1e-6, -1e-9])
    hi = np.array([3.5, TILT_MAX + 1e-6, 0.55 + 1e-9])
    return bool(np.all(axes >= lo) and np.all(axes <= hi))


def test_the_pretrained_agent_carries_the_parcel_past_3000_mm_through_the_plc(cosim: PsmPlcCoSim) -> None:
    policy = load_policy("agents/pretrained/single_actuation_simple")
    episodes = [cosim.run_policy(policy) for _ in range(3)]
    assert sum(ep.success for ep in episodes) >= 2
    for ep in episodes:
        assert _within_limits(np.asarray(ep.axes))
        assert ep.steps < 200 or not ep.success
        assert ep.parcel_x_m[-1] > 1.3 + 0.5  # moved well beyond its start at 1.3 m


def test_the_plcs_limit_supervision_has_the_last_word(cosim: PsmPlcCoSim) -> None:
    """Targets beyond every software limit: the PLC clamps them and latches each axis's fault bit."""
    cosim.reset()
    assert cosim.episode.faults == 0 and cosim._read_word("unit1.fault") == 0  # acknowledged at reset
    for _ in range(25):  # 5 s: long enough for the slide (1 m/s) to reach its 3.5 m end from 0.6 m
        cosim.step_targets([5.0, 0.8, 0.9])
    axes = np.asarray(cosim.episode.axes)
    assert _within_limits(axes)
    assert axes[-1] == pytest.approx([3.5, TILT_MAX, 0.55], abs=1e-5)  # held at the limits, not beyond
    assert cosim.episode.faults & 0b1110 == 0b1110  # slide, tilt and lift soft-limit faults latched
