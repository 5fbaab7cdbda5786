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
        k, status = driver.advance_team(*sim._advance_args(399), sim._team_sync, sim._red,
                                        driver.NO_TRACE)
    finally:
        numba.set_num_threads(was)
    sim.steps_done += k
    assert (k, status) == (399, 0)
    assert sim._team_sync[sync.GATE] == -1  # the solo path was taken
    _same(sim, serial_run)


def _pellets(parallel: bool, team: bool = True, threads: int = 2) -> tuple[dem.Simulation, object]:
    """40 four-sphere wood pellets thrown into a box (kernels/clumps.py inside the step loop)."""
    from dem.bodies_clumps import ClumpSet, ClumpTemplate

    m = Materials(default_cof=0.4, default_cor=0.4, default_corf=0.3)
    m.add_type("p", 5e6, 0.3, 1000.0)
    sim = dem.Simulation(dt=2e-5, materials=m, parallel=parallel, threads=threads)
    sim.thread_team = team
    sim.add_box((-0.03, -0.03, 0.0), (0.03, 0.03, 0.2), "p")
    tpl = ClumpTemplate.wood_pellet(radius_m=2e-3, density_kg_m3=1000.0)
    cs = ClumpSet()
    rng = np.random.default_rng(11)
    for k in range(40):
        q = rng.normal(size=4)
        p = np.array([((k % 4) - 1.5) * 0.012, (((k // 4) % 4) - 1.5) * 0.012, 0.006 + 0.011 * (k // 16)])
        cs.add(sim, tpl, p, 0, quat=q / np.linalg.norm(q), velocity=rng.normal(0, 0.3, 3),
               omega=rng.normal(0, 5, 3))
    sim.add_interaction(cs)
    return sim, cs


def test_clumps_in_the_team_equal_the_serial_loop_bitwise():
    """The clumps' body update runs in the team (each chunk a share of the bodies, between two
    more barriers per step) and gives bitwise the serial loop's particles and bodies."""
    ref, cref = _pellets(parallel=False, threads=2)
    ref.step(300)
    ref.step(500)
    team, cteam = _pellets(parallel=True, team=True)
    regions, creg = _pellets(parallel=True, team=False)
    for sim in (team, regions):
        sim.step(300)
        sim.step(500)
        _same(sim, ref)
    for c in (cteam, creg):
        assert np.array_equal(c.bodies.quat, cref.bodies.quat)
        assert np.array_equal(c.bodies.ang_mom, cref.bodies.ang_mom)
    assert int(team.ctl[driver.C_NBUILD]) >= 3  # rebuilt inside the team's region
    assert np.max(np.abs(cteam.bodies.vel)) > 1e-2  # the bodies moved
    assert team._team_sync[sync.GATE] == 1  # both chunks ran as a team (not the solo path)


@pytest.mark.parametrize("model", [(0.0, 1e9, 20.0, 40.0, 0.0), (1e9, 0.0, 20.0, 40.0, 0.0),
                                   (0.0, 0.0, 1.0, 1e6, 0.0), (0.0, 0.0, 20.0, 40.0, 1e9)])
def test_finish_split_of_any_plan_stays_bitwise(serial_run, model):
    """kernels/balance.py: chunk 0 pre-finishes 0..e-1 before the barrier after the forces and the
    rest is cut at f. Forcing the cost model to extremes before every call (e = bounds[1] or 0,
    f at either end) moves whole ranges between the threads; the results stay the serial ones."""
    from dem.kernels.balance import BAL, MODEL, plan

    sim = _scene(parallel=True, team=True)
    for _ in range(80):
        sim._red[BAL:BAL + MODEL + 1] = (*model, 1.0)
        sim.step(5)
    _same(sim, serial_run)
    b1 = int(sim._bounds[1])
    e, f = plan(np.array(model), b1, sim.n)
    assert 0 <= e <= b1 and e <= f <= sim.n
    if model[1] > model[0]:
        assert e == b1  # chunk 1's pair pass is "much longer": chunk 0 pre-finishes all of its own
    else:
        assert e == 0
    if model[4] > 0:
        assert f == 0  # chunk 0 "always late": chunk 1 finishes every particle after the barrier
    if model[3] > 1e5:  # chunk 1's particles "cost" far more: chunk 0 takes half of them too
        assert abs(f - (b1 + (sim.n - b1) // 2)) <= 1
    assert sim._team_sync[sync.GATE] == 1


def test_plan_balances_the_predicted_arrival_times():
    """plan(): with pair passes P0 < P1 and per-particle finish costs a (chunk 0) and b (chunk 1),
    both threads are predicted to reach the next barrier within one particle's cost."""
    from dem.kernels.balance import plan

    def cost(lo, hi, a, b, b1):  # cycles to finish particles lo..hi-1
        return a * max(min(hi, b1) - lo, 0) + b * max(hi - max(lo, b1), 0)

    cases = ((100e3, 150e3, 20.0, 40.0, 2500, 5000), (150e3, 100e3, 20.0, 40.0, 2500, 5000),
             (100e3, 104e3, 25.0, 30.0, 1000, 5000))
    for p0, p1, a, b, b1, n in cases:
        e, f = plan(np.array([p0, p1, a, b, 0.0]), b1, n)
        t0 = max(p0 + a * e, p1) + cost(e, f, a, b, b1)
        t1 = max(p0 + a * e, p1) + cost(f, n, a, b, b1)
        assert abs(t0 - t1) <= 2 * b, (p0, p1, e, f, t0, t1)
        assert e == (int((p1 - p0) / a) if p1 > p0 else 0)


def test_pin_binds_the_thread_to_one_cpu_and_the_mask_comes_back():
    """sync.pin: chunk t gets the t-th CPU it may use; the saved mask restores the old set."""
    import os

    from numba import njit

    @njit
    def pin_and_read(t, nt, saved, now):
        ok = sync.pin(t, nt, saved)
        sync.affinity(204, now)
        sync.affinity(203, saved)
        return ok

    before = os.sched_getaffinity(0)
    saved, now = np.zeros(16, dtype=np.int64), np.zeros(16, dtype=np.int64)
    ok = pin_and_read(1, 2, saved, now)
    assert os.sched_getaffinity(0) == before
    cpus = {w for w in range(1024) if (int(now[w >> 6]) >> (w & 63)) & 1}
    if len(before) >= 2:
        assert ok and cpus == {sorted(before)[1]}
    else:
        assert not ok and cpus == before


def test_team_trace_shows_the_barriers_hold():
    """With team_trace set, each thread stamps its steps (TSC); a barrier holds if no thread left
    it before its partner arrived, and every step's phases are in order."""
    sim = _scene(parallel=True, team=True)
    sim.team_pin = True  # no timing probe: one call of 150 steps, the first 120 traced
    sim.step(2)
    sim.team_trace = np.zeros((2, 120, driver.TRACE_WIDTH), dtype=np.int64)
    sim.step(150)
    tr = sim.team_trace
    assert sim._team_sync[sync.GATE] == 1
    cols = [driver.T_ARRIVE1, driver.T_LEAVE1, driver.T_PAIR, driver.T_ARRIVE2, driver.T_LEAVE2, driver.T_END]
    assert np.all(np.diff(tr[:, :, cols], axis=2) >= 0)
    assert np.all(tr[:, 1:, driver.T_ARRIVE1] >= tr[:, :-1, driver.T_END])
    for a, lv in ((driver.T_ARRIVE1, driver.T_LEAVE1), (driver.T_ARRIVE2, driver.T_LEAVE2)):
        assert np.all(tr[0, :, lv] >= tr[1, :, a]) and np.all(tr[1, :, lv] >= tr[0, :, a])
    assert np.all(tr[:, :, driver.T_SLEEPS] >= 0)


def test_probe_picks_the_team_mode_and_the_mode_sets_pin_and_spin(serial_run):
    """team_pin=None (default): the timing probe of the first call times the team pinned and not
    (21 steps each, counted in the call) and keeps the faster; the run stays the serial one.
    A mode forced: pinned waits spin SPIN_CYCLES (sync slot 0), unpinned SPIN_SHORT."""
    import math

    sim = _scene(parallel=True, team=True)
    assert sim.team_pin is None
    sim.step(400)
    assert math.isfinite(sim._probed_at) and sim._auto_pin in (True, False)
    assert sim.steps_done == 400
    _same(sim, serial_run)
    sim.team_pin = False
    sim.step(10)
    assert sim._team_sync[sync.PIN_AT] == -1 and sim._team_sync[sync.SPIN_AT] == sync.SPIN_SHORT
    sim.team_pin = True
    sim.step(10)
    assert sim._team_sync[sync.PIN_AT] == 0 and sim._team_sync[sync.SPIN_AT] == 0


def test_off_x86_64_linux_the_thread_teams_are_not_used(monkeypatch):
    # the team's barrier uses x86-64 Linux syscall numbers: elsewhere OpenMP regions or one thread
    from dem.scenes.psm_threads import StepperChoice

    monkeypatch.setattr(sync, "TEAM_SUPPORTED", False)
    m = Materials()
    m.add_type("p", 5e6, 0.3, 2500.0)
    assert dem.Simulation(dt=2e-5, materials=m).thread_team is False
    calls = []
    StepperChoice(None).run(500, lambda n: calls.append(("serial", n)), (),
                            team=lambda n: calls.append(("team", n)))
    assert calls == [("serial", 500)]
    with pytest.raises(ValueError, match="threads=2: .*Linux on x86-64"):
        StepperChoice(2)
