"""MORL-A2C on analytic response surfaces (agents.calibration): rewards, pre-training, re-training."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from calibration.surfaces import surface, surface_table

from agents.calibration import (
    GRID,
    N_ACTIONS,
    CachedEvaluator,
    CalibConfig,
    MorlA2C,
    Target,
    calibrate,
    pretrain,
    reward,
    table_evaluator,
)

TGT = Target(25.7, 30.6, 1.0)


def test_grid_is_table_5_2():
    assert GRID.shape == (11, 8, 11, 11) and GRID.size == 10648
    assert GRID.params((0, 0, 0, 0)) == {"cof": 0.0, "cor": 0.1, "corf": 0.0, "cohesion_j_m3": 0.0}
    assert GRID.params((10, 7, 10, 10)) == {"cof": 1.0, "cor": 0.8, "corf": 1.0, "cohesion_j_m3": 1e5}
    assert N_ACTIONS == 8
    assert GRID.step((3, 3, 3, 3), 0) == (2, 3, 3, 3) and GRID.step((3, 3, 3, 3), 7) == (3, 3, 3, 4)
    assert not GRID.inside(GRID.step((0, 0, 0, 0), 2))


def test_reward_follows_eqs_5_3_to_5_8():
    assert reward(25.7, 30.6, TGT) == 5.0
    assert reward(26.6, 29.7, TGT) == 5.0  # both within 1 deg
    assert reward(0.0, 30.6, TGT) == -1.0
    rs = (1 - 3.0 / 25.7) ** 2
    rd = (1 - 6.0 / 30.6) ** 2
    assert reward(22.7, 36.6, TGT) == pytest.approx(0.5 * (0.5 * rs + 0.5 * rd))
    # one angle in tolerance, the other not: still the scalarised reward, below the hit
    assert reward(25.7, 33.0, TGT) < 0.5
    # a deviation larger than the target earns nothing (not the growing literal square)
    assert reward(80.0, 30.6, TGT) == pytest.approx(0.25 * 1.0)


def test_cached_evaluator_counts_new_states_only():
    calls = []
    ev = CachedEvaluator(lambda p: (calls.append(p), surface(p))[1])
    ev((1, 2, 3, 4))
    ev((1, 2, 3, 4))
    ev((1, 2, 3, 5))
    assert ev.calls == 2 and len(calls) == 2


def test_table_evaluator_refuses_missing_entries():
    s, d = surface_table()
    s[0, 0, 0, 0] = np.nan
    ev = table_evaluator(s, d)
    assert ev(GRID.params((1, 0, 0, 0))) == pytest.approx(surface(GRID.params((1, 0, 0, 0))))
    with pytest.raises(ValueError, match="finish the sweep"):
        ev(GRID.params((0, 0, 0, 0)))


@pytest.fixture(scope="module")
def pretrained():
    s, d = surface_table()
    agent = MorlA2C(CalibConfig(seed=0))
    returns = pretrain(agent, table_evaluator(s, d), TGT, episodes=3000, target_jitter_deg=3.0)
    return agent, returns


def test_pretraining_learns_to_reach_the_target_quickly(pretrained):
    agent, returns = pretrained
    # an untrained agent wanders; a trained one reaches the +5 within a few steps from anywhere
    fresh = MorlA2C(CalibConfig(seed=1))
    steps_trained, steps_fresh = [], []
    for seed in range(10):
        for a, out in ((agent, steps_trained), (fresh, steps_fresh)):
            res = calibrate(copy.deepcopy(a), surface, TGT, max_evaluations=300, seed=seed, learn=False)
            out.append(res.iterations if res.success else 10**4)
    assert np.median(steps_trained) <= 20
    assert np.median(steps_trained) < 0.5 * np.median(steps_fresh)


def test_retraining_on_a_shifted_material(pretrained):
    """The pre-trained agent calibrates a 'material' 2 deg off the proxy in few evaluations."""
    agent, _ = pretrained
    counts = []
    for seed in range(10):
        res = calibrate(copy.deepcopy(agent), lambda p: surface(p, 2.0), TGT, max_evaluations=200,
                        seed=100 + seed)
        assert not res.success or TGT.hit(*res.angles)
        counts.append(res.evaluations if res.success else 10**4)
    assert np.median(counts) <= 12, counts
