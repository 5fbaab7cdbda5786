"""The two-mass oscillator split into two pythonfmu FMUs (issue 2, test b, local half).

    wall --k1,c1-- [m1] --kc,cc-- [m2] --k2,c2-- wall
          FMU mass1: in F_c, out x1 v1    FMU mass2: in x1 v1, out x2 v2 F_c

Checked against (1) a hand-written twin of each coupling scheme in numpy (same RK4 inside,
inputs held over the step), to round-off; (2) the exact solution of the monolithic 4x4
linear system (matrix exponential), for the coupling error and its order.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.master import Cosimulation
from cosim.recorders import MemoryRecorder
from cosim.scenario import Scenario

M1, K1, C1, M2, K2, C2, KC, CC = 1.0, 10.0, 0.1, 1.0, 10.0, 0.1, 20.0, 0.2  # kg, N/m, N s/m
X0 = np.array([1.0, 0.0, 0.0, 0.0])  # x1, v1, x2, v2 at t=0 (m, m/s)
N_SUB = 10  # RK4 substeps inside each FMU


def run(scenario: dict, tmp_path) -> MemoryRecorder:
    rec = MemoryRecorder()
    Cosimulation.from_scenario(Scenario.model_validate(scenario), tmp_path, recorders=[rec]).run()
    return rec


def rk4(f, y, h, n):
    dt = h / n
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def twin(h: float, steps: int, gauss_seidel: bool) -> np.ndarray:
    """The coupling scheme by hand: rows (x1, v1, x2, v2, F_c) after each step."""
    s1, s2 = X0[:2].copy(), X0[2:].copy()
    force = KC * (s2[0] - s1[0]) + CC * (s2[1] - s1[1])
    rows = []
    for _ in range(steps):
        f_held, x1_held, v1_held = force, s1[0], s1[1]
        s1 = rk4(lambda s, f=f_held: np.array([s[1], (-K1 * s[0] - C1 * s[1] + f) / M1]), s1, h, N_SUB)
        if gauss_seidel:  # mass2 consumes mass1's outputs of this very step
            x1_held, v1_held = s1

        def f2(s, x1=x1_held, v1=v1_held):
            fc = KC * (s[0] - x1) + CC * (s[1] - v1)
            return np.array([s[1], (-K2 * s[0] - C2 * s[1] - fc) / M2])

        s2 = rk4(f2, s2, h, N_SUB)
        force = KC * (s2[0] - x1_held) + CC * (s2[1] - v1_held)
        rows.append([*s1, *s2, force])
    return np.array(rows)


def exact(t: np.ndarray) -> np.ndarray:
    """The monolithic system x' = A x, solved by eigen-decomposition (A is diagonalisable here)."""
    a = np.array([
        [0, 1, 0, 0],
        [-(K1 + KC) / M1, -(C1 + CC) / M1, KC / M1, CC / M1],
        [0, 0, 0, 1],
        [KC / M2, CC / M2, -(K2 + KC) / M2, -(C2 + CC) / M2],
    ])
    lam, vec = np.linalg.eig(a)
    coef = np.linalg.solve(vec, X0)
    return np.real(np.array([vec @ (coef * np.exp(lam * ti)) for ti in t]))


COLUMNS = ["mass1.x1", "mass1.v1", "mass2.x2", "mass2.v2", "mass2.F_c"]


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_master_equals_the_hand_written_scheme(algorithm, msd_scenario, tmp_path):
    rec = run(msd_scenario(algorithm, step=0.01, stop=2.0), tmp_path)
    ours = np.column_stack([rec[c] for c in COLUMNS])[1:]  # row 0 is t=0
    ref = twin(0.01, 200, gauss_seidel=algorithm == "gauss-seidel")
    np.testing.assert_allclose(rec.time[1:], 0.01 * np.arange(1, 201), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)


def test_gauss_seidel_consumes_outputs_of_the_same_step(msd_scenario, tmp_path):
    """After one step the schemes differ exactly as theory says: only mass2's inputs differ."""
    jac = run(msd_scenario("jacobi", step=0.01, stop=0.01), tmp_path)
    gs = run(msd_scenario("gauss-seidel", step=0.01, stop=0.01), tmp_path)
    # mass1 saw the same (initial) force in both schemes: identical after step 1
    assert jac["mass1.x1"][1] == gs["mass1.x1"][1]
    # mass2 saw x1(0) = 1 under Jacobi but x1(dt) < 1 under Gauss-Seidel: it is pulled less far
    assert gs["mass1.x1"][1] < 1.0
    assert gs["mass2.x2"][1] < jac["mass2.x2"][1]
    ref_gs = twin(0.01, 1, gauss_seidel=True)[0]
    assert gs["mass2.x2"][1] == pytest.approx(ref_gs[2], abs=1e-15)


def coupling_error(msd_scenario, tmp_path, algorithm: str, h: float, stop: float = 2.0) -> float:
    rec = run(msd_scenario(algorithm, step=h, stop=stop), tmp_path)
    ref = exact(rec.time)
    ours = np.column_stack([rec[c] for c in COLUMNS[:4]])
    return float(np.max(np.abs(ours - ref)))


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_step_halving_shows_first_order_coupling_error(algorithm, msd_scenario, tmp_path):
    errors = [coupling_error(msd_scenario, tmp_path, algorithm, h) for h in (0.01, 0.005, 0.0025)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[2] < 0.2  # m, m/s: it converges to the monolithic solution (from 1 m, 5 m/s swings)
    for ratio in ratios:
        assert 1.7 < ratio < 2.3, (errors, ratios)


def test_gauss_seidel_error_is_smaller_than_jacobi(msd_scenario, tmp_path):
    """One of the two delays is gone, so the first-order error constant is smaller."""
    jac = coupling_error(msd_scenario, tmp_path, "jacobi", 0.01)
    gs = coupling_error(msd_scenario, tmp_path, "gauss-seidel", 0.01)
    assert gs < 0.5 * jac, (gs, jac)  # measured here: 0.21 against 0.72
