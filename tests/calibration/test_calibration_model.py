"""The response model and the model-based MORL calibration (agents.calibration_model)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from calibration.surfaces import surface, surface_table

from agents.calibration import GRID, CalibConfig, MorlA2C, Target, calibrate, pretrain, table_evaluator
from agents.calibration_model import PlanConfig, ResponseModel, calibrate_planned, smooth_table

TGT = Target(30.0, 34.0, 1.0)


def _flat_states(n: int, seed: int) -> list[tuple[int, ...]]:
    rng = np.random.default_rng(seed)
    return [GRID.random(rng) for _ in range(n)]


def test_model_without_data_is_the_prior_with_its_spread():
    s, d = surface_table()
    m = ResponseModel(s, d, PlanConfig(linear_sd_deg=0.0, residual_sd_deg=6.0, noise_sd_deg=1.5))
    assert np.allclose(m.mean[:, 0], s.ravel()) and np.allclose(m.mean[:, 1], d.ravel())
    assert np.allclose(m.sd, math.hypot(6.0, 1.5))


def test_model_learns_a_global_offset_from_a_few_states():
    """A material 5 deg steeper (static) and 3 deg steeper (dynamic) than the proxy everywhere: after
    six simulated states the linear part carries the offset to states far from them."""
    s, d = surface_table()
    rms = {}
    for lin in (0.0, 4.0):
        m = ResponseModel(s, d, PlanConfig(noise_sd_deg=0.5, linear_sd_deg=lin))
        for idx in _flat_states(6, 1):
            a, b = surface(GRID.params(idx))
            m.add(idx, (a + 5.0, b + 3.0))
        err = m.mean - np.stack([s.ravel() + 5.0, d.ravel() + 3.0], axis=1)
        rms[lin] = np.sqrt(np.mean(err ** 2, axis=0))
        if lin:
            assert np.median(np.abs(err), axis=0).max() < 1.0  # within the tolerance of Table 5.1
    assert (rms[4.0] < 0.4 * rms[0.0]).all()  # the RBF part alone forgets the offset away from the data


def test_model_interpolates_its_data_within_the_noise_and_is_surer_there():
    s, d = surface_table()
    m = ResponseModel(np.zeros_like(s), np.zeros_like(d), PlanConfig(noise_sd_deg=0.5))
    states = _flat_states(8, 2)
    for idx in states:
        m.add(idx, surface(GRID.params(idx)))
    for idx in states:
        k = GRID.flat(idx)
        assert m.mean[k] == pytest.approx(np.array(surface(GRID.params(idx))), abs=1.0)
    seen = [GRID.flat(i) for i in states]
    assert m.sd[seen].max() < np.median(m.sd)


def test_hit_probability_is_a_probability_and_peaks_in_tolerance():
    s, d = surface_table()
    m = ResponseModel(s, d)
    p = m.hit_probability(TGT)
    assert p.min() >= 0.0 and p.max() <= 1.0
    best = int(np.argmax(p))
    assert abs(s.ravel()[best] - TGT.static_deg) < 2.0 and abs(d.ravel()[best] - TGT.dynamic_deg) < 2.0


def test_smooth_table_keeps_trends_and_refuses_gaps():
    s, d = surface_table()
    noisy = s + np.random.default_rng(0).normal(0.0, 3.0, s.shape)
    ss, _, info = smooth_table(noisy, d)
    assert np.sqrt(np.mean((ss - s) ** 2)) < 1.5  # the noise (3 deg sd) is mostly removed
    assert info["degree"] >= 1
    s_gap = s.copy()
    s_gap[0, 0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="complete table"):
        smooth_table(s_gap, d)


@pytest.fixture(scope="module")
def model_agent():
    s, d = surface_table()
    agent = MorlA2C(CalibConfig(seed=0))
    pretrain(agent, table_evaluator(s, d), TGT, 300, target_jitter_deg=3.0)
    return agent


def test_planning_calibrates_a_shifted_material_in_fewer_evaluations(model_agent):
    """The material is the proxy shifted by 4 deg: the planned calibration hits in a few DEM
    evaluations from every start (7 in the median when written), fewer than one grid step per
    evaluation."""
    prior = surface_table()
    material = lambda p: surface(p, 4.0)  # noqa: E731
    planned, stepped = [], []
    for k in range(5):
        r = calibrate_planned(copy.deepcopy(model_agent), material, TGT, prior, max_evaluations=40,
                              seed=100 + k,
                              cfg=PlanConfig(retrain_episodes=5))
        assert r.success and TGT.hit(*r.angles)
        planned.append(r.evaluations)
        s = calibrate(copy.deepcopy(model_agent), material, TGT, 40, seed=100 + k, mask_off_grid=True)
        stepped.append(s.evaluations if s.success else 41)
    assert np.median(planned) <= 10, planned  # the goal for the live median
    assert np.median(planned) < np.median(stepped), (planned, stepped)


def test_lower_bound_of_one_grid_step_per_evaluation():
    """1 + L1 distance to the nearest hit, median over all starts: a hit in the corner gives
    1 + the median of a sum of four symmetric uniform indices = 1 + (10 + 7 + 10 + 10) / 2."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
    from calibration_vs_baselines import steps_lower_bound

    assert steps_lower_bound([(0, 0, 0, 0)]) == pytest.approx(19.5)
    # hits along the whole COF axis: only the other three indices count
    assert steps_lower_bound([(i, 0, 0, 0) for i in range(11)]) == pytest.approx(1 + (7 + 10 + 10) / 2)
    assert math.isnan(steps_lower_bound([]))


def test_expected_improvement_matches_monte_carlo():
    """EI of the normalised deviation D = max(|ds|, |dd|) / tol against sampled readings."""
    from agents.calibration_model import acquisition

    s, d = surface_table()
    m = ResponseModel(s, d, PlanConfig(linear_sd_deg=0.0, residual_sd_deg=2.0, noise_sd_deg=0.5))
    cand = np.array([GRID.flat(i) for i in _flat_states(5, 4)])
    m.mean[cand] = np.array([TGT.static_deg, TGT.dynamic_deg]) + np.array([[0, 0], [1, 2], [3, -1], [-4, 4],
                                                                          [0.5, 6]])
    best = 3.0
    ei = acquisition(m, cand, TGT, PlanConfig(acquisition="ei"), best)
    rng = np.random.default_rng(0)
    sd = m.sd[cand]
    for j, k in enumerate(cand):
        z = rng.normal(size=(200_000, 2)) * sd[j] + m.mean[k]
        dev = np.max(np.abs(z - [TGT.static_deg, TGT.dynamic_deg]), axis=1) / TGT.tolerance_deg
        assert ei[j] == pytest.approx(np.mean(np.maximum(best - dev, 0.0)), abs=2e-3, rel=0.02)
    assert int(np.argmax(ei)) == 0


def test_trust_model_drops_a_useless_prior_and_keeps_a_right_one():
    """A proxy table whose entries are shuffled over the grid loses its weight after a few states; a
    right proxy keeps it. (A proxy off by a constant, or with its trends reversed, is no test: the
    linear part of the proxy model learns an offset and a negative slope in the proxy's angles.)"""
    from agents.calibration_model import TrustModel

    s, d = surface_table()
    perm = np.random.default_rng(0).permutation(GRID.size)
    cfg = PlanConfig(trust_prior=True)
    useless = TrustModel(s.ravel()[perm].reshape(s.shape), d.ravel()[perm].reshape(d.shape), cfg)
    right = TrustModel(s, d, cfg)
    for idx in _flat_states(6, 5):
        a = surface(GRID.params(idx))
        useless.add(idx, a)
        right.add(idx, a)
    assert useless.weights[0] < 0.15, useless.weights
    assert right.weights[0] > 0.9, right.weights
    assert sum(w for w, *_ in right.components()) == pytest.approx(1.0)
    mix = useless.weights @ np.array([m.mean for m in useless.models]).reshape(2, -1)
    assert np.allclose(useless.mean.ravel(), mix)


def test_local_refinement_stays_near_the_best_state():
    from agents.calibration_model import _near, choose

    assert len(_near(GRID, GRID.flat((5, 4, 5, 5)))) == 8 + 32  # L1 1: 8 states; L1 2: 8 + 24
    assert len(_near(GRID, GRID.flat((0, 0, 0, 0)))) == 4 + 4 + 6
    s, d = surface_table()
    cfg = PlanConfig(refine_within=2.0, acquisition="ei")
    m = ResponseModel(s, d, cfg)
    best = (2, 3, 4, 5)
    simulated = {GRID.flat(best): (TGT.static_deg + 1.5, TGT.dynamic_deg - 0.5),
                 GRID.flat((9, 1, 9, 9)): (TGT.static_deg + 9.0, TGT.dynamic_deg)}
    k = choose(m, set(range(GRID.size)), TGT, cfg, simulated)
    assert 0 < np.abs(np.array(GRID.unflat(k)) - best).sum() <= 2
    far = choose(m, set(range(GRID.size)), TGT, PlanConfig(acquisition="ei"), simulated)
    assert far not in simulated
    with pytest.raises(ValueError, match="acquisition"):
        choose(m, {0, 1}, TGT, PlanConfig(acquisition="ucb"), {})


@pytest.mark.parametrize("variant", [{"acquisition": "ei", "trust_prior": True, "refine_within": 2.0},
                                     {"acquisition": "hit_floor", "trust_prior": True}])
def test_planning_with_the_new_acquisitions_calibrates_a_shifted_material(model_agent, variant):
    prior = surface_table()
    material = lambda p: surface(p, 4.0)  # noqa: E731
    counts = []
    for k in range(3):
        r = calibrate_planned(copy.deepcopy(model_agent), material, TGT, prior, max_evaluations=40,
                              seed=100 + k, cfg=PlanConfig(retrain_episodes=5, **variant))
        assert r.success and TGT.hit(*r.angles)
        counts.append(r.evaluations)
    assert np.median(counts) <= 12, counts


def test_named_variants_and_a_flat_prior():
    from agents.calibration_model import VARIANTS, make_model, plan_config

    s, d = surface_table()
    flat = make_model((s, d), plan_config("ei_flat"))
    assert np.allclose(flat.mean[:, 0], s.mean()) and np.allclose(flat.mean[:, 1], d.mean())
    assert plan_config("hit") == PlanConfig(**VARIANTS["hit"]) and plan_config("ei").acquisition == "ei"
    with pytest.raises(ValueError, match="variant"):
        plan_config("nope")
