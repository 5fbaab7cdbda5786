"""Energy conservation of an elastic, frictionless gas in a box, and bitwise checkpoints."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import dem
from dem.insertion import random_in_box
from dem.materials import Materials


def _elastic_energy(sim) -> float:
    """Kinetic + Hertz elastic energy (8/15 E* sqrt(R*) d^(5/2)) of pairs and walls, J."""
    st = sim.state
    x, r = st.x, st.radius
    e_eff = sim.pair_table[0, 0, 0]
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    rs = r[:, None] + r[None]
    i, j = np.nonzero(np.triu(d < rs, 1))
    reff = r[i] * r[j] / (r[i] + r[j])
    pe = np.sum(8.0 / 15.0 * e_eff * np.sqrt(reff) * (rs[i, j] - d[i, j]) ** 2.5)
    e_wall = sim.pair_table[0, 1, 0]
    for w in sim.walls:
        delta = r - w.distance(x)
        hit = delta > 0
        pe += np.sum(8.0 / 15.0 * e_wall * np.sqrt(r[hit]) * delta[hit] ** 2.5)
    return sim.kinetic_energy() + pe


def test_energy_drift_of_an_elastic_gas_is_below_half_a_percent():
    m = Materials(default_cof=0.0, default_cor=1.0)
    m.add_type("p", 1e7, 0.3, 2500.0)
    m.add_type("wall", 1e7, 0.3, 2500.0)
    sim = dem.Simulation(dt=2e-6, materials=m, gravity=(0, 0, 0))
    side = 0.06
    sim.add_box((0, 0, 0), (side, side, side), "wall", top=True)
    x, r = random_in_box((0, 0, 0), (side, side, side), np.full(1000, 1.5e-3), seed=7)
    assert len(r) == 1000
    v = np.random.default_rng(1).normal(0.0, 0.5, (1000, 3))
    sim.add_particles(x, r, 0, v=v)
    e0 = _elastic_energy(sim)
    worst, collisions = 0.0, int(sim.ctl[1])
    for _ in range(20):
        sim.step(5000)  # 1e5 steps in all
        worst = max(worst, abs(_elastic_energy(sim) / e0 - 1.0))
    assert sim.steps_done == 100_000
    assert worst < 5e-3
    assert int(sim.ctl[1]) - collisions > 50  # the list was rebuilt: the gas really moved and mixed
    speeds = np.linalg.norm(sim.state.v, axis=1)
    assert np.std(speeds) > 0.1  # still a gas with a spread of speeds (nothing froze)


def _scene(parallel: bool | None = None) -> dem.Simulation:
    m = Materials(default_cof=0.5, default_cor=0.4, default_corf=0.1, default_cohesion_j_m3=1e4)
    m.add_type("p", 5e6, 0.3, 2500.0)
    m.add_type("wall", 5e6, 0.3, 2500.0)
    sim = dem.Simulation(dt=2e-5, materials=m, parallel=parallel)
    sim.add_box((0, 0, 0), (0.03, 0.03, 0.05), "wall")
    sim.add_cylinder((0.015, 0.0, 0.005), (0, 1, 0), 0.004, "wall", inside=False, omega_rad_s=3.0)
    sim.add_plane((0, 0, 0.05), (0, 0, -1), "wall", velocity=(0.0, 0.0, -0.05), name="piston")
    rng = np.random.default_rng(2)
    x, r = random_in_box((0, 0, 0.012), (0.03, 0.03, 0.045), rng.uniform(1e-3, 1.5e-3, 300), seed=3)
    sim.add_particles(x, r, 0, v=rng.normal(0, 0.1, (len(r), 3)))
    return sim


CONTINUE = textwrap.dedent("""
    import sys, numpy as np, dem
    sim = dem.Simulation.load(sys.argv[1])
    sim.step(500)
    st = sim.state
    np.savez(sys.argv[2], x=st.x, v=st.v, omega=st.omega, force=st.force, time=sim.time)
""")


def test_checkpoint_continues_bitwise_in_a_new_process(tmp_path):
    ref = _scene()
    ref.step(1000)
    sim = _scene()
    sim.step(500)
    path = tmp_path / "half.npz"
    sim.save(path)
    out = tmp_path / "out.npz"
    subprocess.run([sys.executable, "-c", CONTINUE, str(path), str(out)], check=True, timeout=300)
    got = np.load(out)
    for k in ("x", "v", "omega", "force"):
        assert np.array_equal(got[k], getattr(ref.state, k)), k
    assert float(got["time"]) == ref.time
    assert np.max(np.abs(ref.state.v)) > 1e-3  # things were moving, so equality means something
    assert int(ref.ctl[1]) > 2


def test_serial_and_parallel_kernels_agree_bitwise():
    a, b = _scene(parallel=False), _scene(parallel=True)
    a.step(100)
    b.step(100)
    for k in ("x", "v", "omega", "force", "torque"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k
    assert np.max(np.abs(a.state.force)) > 0


def test_checkpoint_to_bytes_round_trip():
    import io

    sim = _scene()
    sim.step(50)
    buf = io.BytesIO()
    sim.save(buf)
    again = dem.Simulation.load(io.BytesIO(buf.getvalue()))
    sim.step(50)
    again.step(50)
    assert np.array_equal(again.state.x, sim.state.x) and again.time == sim.time


def test_load_reports_what_is_missing(tmp_path):
    with pytest.raises(dem.DemError, match="no such checkpoint"):
        dem.Simulation.load(tmp_path / "nope.npz")


def test_bad_particles_are_reported_with_the_field():
    sim = dem.Simulation(dt=1e-5, materials=dem.materials.single())
    with pytest.raises(dem.DemError, match=r"radius: 1 values are not > 0 m.*mtype"):
        sim.add_particles([[0, 0, 0], [1, 1, 1]], [1e-3, -1.0], mtype=7)
    with pytest.raises(dem.DemError, match="no particles"):
        sim.step(1)
    assert math.isfinite(sim.time)
