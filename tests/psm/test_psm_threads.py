"""The PSM stepper on one thread and as a team of two (dem/kernels/psm_stepper.py): the same
arithmetic in the same order, so the same state bit for bit, whichever the scene picks."""

from __future__ import annotations

import numpy as np
import pytest

from dem.scenes.psm import PsmScene
from dem.scenes.psm_threads import StepperChoice, team_work
from dem.scenes.psm_wave import ScriptedWave, run_wave


def _run(scene07, threads: int | None, seconds: float) -> PsmScene:
    s = PsmScene(scene07.params, threads=threads)
    s.load_state(scene07.save_state())
    run_wave(s, ScriptedWave(), seconds)
    return s


def test_two_threads_give_the_one_thread_state_bit_for_bit(scene07):
    """0.4 s of the scripted wave (the lift: film on the effector, parcel on the film, bonds
    between the two threads' columns all loaded)."""
    one, two = _run(scene07, 1, 0.4), _run(scene07, 2, 0.4)
    assert two.stepper.team and not one.stepper.team
    assert one.counts[2] > 10  # the effector carries the film: the contact thread has work
    for name in ("x", "v", "omega", "force", "torque"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
    np.testing.assert_array_equal(one.bonds.hist, two.bonds.hist)
    np.testing.assert_array_equal(one.parcels.pos, two.parcels.pos)
    np.testing.assert_array_equal(one.parcels.ang_mom, two.parcels.ang_mom)
    np.testing.assert_array_equal(one.mforce, two.mforce)
    assert np.abs(one.x - scene07.x).max() > 0.05  # the film did move


def test_the_automatic_choice_times_both_and_keeps_the_state(scene07):
    auto = _run(scene07, None, 0.2)
    assert set(auto.stepper.last_timing) == {1, 2} and min(auto.stepper.last_timing.values()) > 0
    np.testing.assert_array_equal(auto.x, _run(scene07, 1, 0.2).x)


def test_team_split_covers_every_bond_once_per_owner(scene07):
    """Each thread computes every bond touching its spheres; a bond across the split is computed by
    both, the thread not owning its first sphere keeping a copy of its history."""
    s = scene07
    pairs = s.bonds.pairs
    w = team_work(s.shape[1], pairs, np.zeros((2, len(pairs), 9)), s.mass, s.inertia, s.flags)
    tlist, tuse2, tlen, bounds = w[5], w[6], w[7], w[8]
    assert bounds[0] == 0 and bounds[2] == s.n_film and bounds[1] % s.shape[1] == 0
    owner = np.searchsorted(bounds, pairs, side="right") - 1
    for t in range(2):
        mine = set(np.nonzero((owner == t).any(1))[0])
        assert set(tlist[t, :tlen[t]].tolist()) == mine
        cross = tlist[t, :tlen[t]][tuse2[t, :tlen[t]] == 1]
        assert np.all(owner[cross, 0] != t) and np.all(owner[cross, 1] == t)
    n_cross = int((owner[:, 0] != owner[:, 1]).sum())
    assert n_cross == s.shape[1]  # one column boundary: one X bond per row
    assert tlen.sum() == len(pairs) + n_cross


def test_bad_thread_count_is_refused():
    with pytest.raises(ValueError, match="threads=3"):
        StepperChoice(3)


def test_the_split_moves_towards_the_thread_that_waited():
    choice = StepperChoice(2)
    red = np.zeros(16)
    red[2], red[3], red[11] = 1.0, 5e6, 1e6  # thread 0 waited five times longer: it has too little
    assert choice.balance(red, ncol=72) and choice.split == pytest.approx(0.6 + 1 / 72)
    assert not choice.balance(red, ncol=72)  # the same results are not read twice
    red[2], red[3], red[11] = 1.0, 1.0e6, 1.05e6  # within 10 %: balanced
    assert not choice.balance(red, ncol=72)


def test_a_team_member_without_partner_runs_alone(scene07):
    """If the second thread never starts (sync.JOIN_CYCLES), the first runs every step itself."""
    from dem.kernels.psm_team import team_finish, team_prepare, team_steps

    s = PsmScene(scene07.params, threads=1)
    s.load_state(scene07.save_state())
    ref = PsmScene(scene07.params, threads=1)
    ref.load_state(scene07.save_state())
    ref.advance(0.01)
    args = s._packed()
    team_prepare(args[-1])
    team_steps(0, 100, *args)
    team_finish(args[-2], args[3], args[-1])
    assert args[-1][10][2] == 0.0  # not as a team
    np.testing.assert_array_equal(s.x, ref.x)
    np.testing.assert_array_equal(s.parcels.pos, ref.parcels.pos)
