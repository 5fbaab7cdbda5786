"""The thread team (driver.advance_team: one parallel region per step(n) call, chunks meeting at
spin-then-sleep barriers) against the two-region loop and the serial kernels: bitwise equal,
through rebuilds, moving walls, a neighbour-row overflow and the solo fallback."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import dem
from dem.insertion import random_in_box
from dem.kernels import driver, sync
from dem.materials import Materials

FIELDS = ("x", "v", "omega", "force", "torque")


def _scene(parallel: bool, team: bool = True) -> dem.Simulation:
    m = Materials(default_cof=0.5, default_cor=0.4, default_corf=0.1, default_cohesion_j_m3=1e4)
    m.add_type("p", 5e6, 0.3, 2500.0)
    m.add_type("wall", 5e6, 0.3, 2500.0)
    sim = dem.Simulation(dt=2e-5, materials=m, parallel=parallel, threads=2)
    sim.thread_team = team
    sim.add_box((0, 0, 0), (0.03, 0.03, 0.05), "wall")
    sim.add_cylinder((0.015, 0.0, 0.005), (0, 1, 0), 0.004, "wall", inside=False, omega_rad_s=3.0)
    sim.add_plane((0, 0, 0.05), (0, 0, -1), "wall", velocity=(0.0, 0.0, -0.05), name="piston")
    rng = np.random.default_rng(5)
    x, r = random_in_box((0, 0, 0.012), (0.03, 0.03, 0.045), rng.uniform(1.0e-3, 1.6e-3, 400), seed=7)
    sim.add_particles(x, r, 0, v=rng.normal(0, 0.3, (len(r), 3)))
    return sim


def _same(a: dem.Simulation, b: dem.Simulation) -> None:
    for f in FIELDS:
        assert np.array_equal(getattr(a.state, f), getattr(b.state, f)), f


@pytest.fixture(scope="module")
def serial_run():
    sim = _scene(parallel=False)
    sim.step(400)
    return sim


def test_team_equals_serial_and_two_region_loop_bitwise(serial_run):
    team, old = _scene(parallel=True, team=True), _scene(parallel=True, team=False)
    team.step(150)  # several calls: the team restarts at each
    team.step(250)
    old.step(400)
    _same(team, serial_run)
    _same(old, serial_run)
    assert int(team.ctl[driver.C_NBUILD]) >= 3  # rebuilt inside the team's region
    assert np.max(np.abs(team.state.v)) > 1e-2  # things moved, so equality means something
    waits = team.team_wait_fraction()
    assert len(waits) == 2 and all(0.0 <= w < 1.0 for w in waits)


def test_row_overflow_inside_the_team_grows_the_rows_and_stays_bitwise(serial_run):
    sim = _scene(parallel=True, team=True)
    sim.step(1)
    k = int(sim.ctl[driver.C_LONGEST])
    sim._alloc(sim._cap, k)  # rows exactly as wide as the longest: a later rebuild overflows
    sim.step(399)
    assert sim._k > k
    _same(sim, serial_run)


def test_team_runs_alone_when_its_partner_never_starts(serial_run):
    """One OpenMP thread for two chunks: chunk 0 waits JOIN_CYCLES, then runs every chunk itself
    (the partner, when it runs, finds the gate closed and returns); still bitwise."""
    sim = _scene(parallel=True, team=True)
    sim.step(1)
    was = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        k, status = driver.advance_team(*sim._advance_args(399), sim._team_sync, sim._red)
    finally:
        numba.set_num_threads(was)
    sim.steps_done += k
    assert (k, status) == (399, 0)
    assert sim._team_sync[sync.GATE] == -1  # the solo path was taken
    _same(sim, serial_run)
