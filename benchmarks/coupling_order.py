"""Coupling error of the two-FMU mass-spring-damper against the exact monolithic solution.

Runs scenarios/msd_jacobi.yaml (without its event) through the master at communication
steps h, h/2, h/4, ... for Jacobi and Gauss-Seidel, compares with the matrix-exponential
solution of the coupled 4x4 linear system, and prints the error, the ratio between
successive halvings and the observed order (log2 of the ratio; 1 = first-order coupling).
Ends with one line `BENCH ...`.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cosim.master import Cosimulation  # noqa: E402
from cosim.recorders import MemoryRecorder  # noqa: E402
from cosim.scenario import Scenario, load_scenario  # noqa: E402

STOP_S = 2.0
STEPS_S = (0.02, 0.01, 0.005, 0.0025, 0.00125)


def exact(t: np.ndarray, p: dict[str, float], x0: np.ndarray) -> np.ndarray:
    """x' = A x for (x1, v1, x2, v2), by eigen-decomposition."""
    m1, k1, c1, m2, k2, c2, kc, cc = (p[k] for k in ("m1", "k1", "c1", "m2", "k2", "c2", "kc", "cc"))
    a = np.array([
        [0, 1, 0, 0],
        [-(k1 + kc) / m1, -(c1 + cc) / m1, kc / m1, cc / m1],
        [0, 0, 0, 1],
        [kc / m2, cc / m2, -(k2 + kc) / m2, -(c2 + cc) / m2],
    ])
    lam, vec = np.linalg.eig(a)
    coef = np.linalg.solve(vec, x0)
    return np.real(np.array([vec @ (coef * np.exp(lam * ti)) for ti in t]))


def coupling_error(base: Scenario, algorithm: str, step_s: float) -> tuple[float, float]:
    """(max abs error over x1, v1, x2, v2; wall seconds) of one run."""
    data = base.model_dump(by_alias=True)
    data.update(algorithm=algorithm, step_size=step_s, stop_time=STOP_S, events=[],
                recording={"variables": ["mass1.x1", "mass1.v1", "mass2.x2", "mass2.v2"]})
    rec = MemoryRecorder()
    start = time.perf_counter()
    Cosimulation.from_scenario(Scenario.model_validate(data), REPO / "scenarios", recorders=[rec]).run()
    wall = time.perf_counter() - start
    p = {**base.participants[0].parameters, **base.participants[1].parameters}
    x0 = np.array([base.participants[0].start_values["x1"], base.participants[0].start_values["v1"],
                   base.participants[1].start_values["x2"], base.participants[1].start_values["v2"]])
    ours = np.column_stack([rec[n] for n in rec.columns])
    return float(np.max(np.abs(ours - exact(rec.time, p, x0)))), wall


def main() -> None:
    base, _ = load_scenario(REPO / "scenarios" / "msd_jacobi.yaml")
    orders: dict[str, float] = {}
    print(f"coupling error of the two-mass oscillator over {STOP_S} s (max over x1, v1, x2, v2)")
    print(f"{'algorithm':<14}{'step [s]':>10}{'error':>12}{'ratio':>8}{'order':>8}{'wall [s]':>10}")
    errors_at: dict[str, list[float]] = {}
    for algorithm in ("jacobi", "gauss-seidel"):
        errors = []
        for h in STEPS_S:
            err, wall = coupling_error(base, algorithm, h)
            ratio = errors[-1] / err if errors else math.nan
            errors.append(err)
            order = math.log2(ratio) if errors[:-1] else math.nan
            print(f"{algorithm:<14}{h:>10g}{err:>12.4e}{ratio:>8.3f}{order:>8.3f}{wall:>10.3f}")
        orders[algorithm] = math.log2(errors[-2] / errors[-1])
        errors_at[algorithm] = errors
    gain = errors_at["jacobi"][-1] / errors_at["gauss-seidel"][-1]
    print(f"Gauss-Seidel error is {gain:.2f}x smaller than Jacobi at h = {STEPS_S[-1]} s")
    print(f"BENCH jacobi_order={orders['jacobi']:.3f} gs_order={orders['gauss-seidel']:.3f} "
          f"jacobi_err={errors_at['jacobi'][-1]:.4e} gs_err={errors_at['gauss-seidel'][-1]:.4e} "
          f"jacobi_over_gs={gain:.2f}")


if __name__ == "__main__":
    main()
