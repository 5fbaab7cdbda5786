"""The PSM twin's time-step limit (dem/scenes/psm_stability.py): the formula against the
stepper's own scheme, and where the default dt sits."""

from __future__ import annotations

import math

import pytest

from dem.scenes.psm_stability import critical_time_step, mode_limit
from dem.scenes.psm_wave import ScriptedWave, run_wave


def _verlet_amplitude(k: float, m: float, c: float, dt: float, steps: int = 3000) -> float:
    """The stepper's scheme on one damped spring: kick, drift, force from the new position and
    the half-step velocity, kick. Returns the final |x| from x0 = 1 (inf once it overflowed)."""
    x, v = 1.0, 0.0
    f = -k * x
    for _ in range(steps):
        v += 0.5 * dt * f / m
        x += v * dt
        f = -k * x - c * v
        v += 0.5 * dt * f / m
    return abs(x) if math.isfinite(x) else math.inf


@pytest.mark.parametrize("zeta", [0.0, 0.6, 1.16, 3.0])
def test_mode_limit_is_where_the_stepper_scheme_turns_unstable(zeta):
    k, m = 8000.0, 3.5e-3
    c = 2.0 * zeta * math.sqrt(k * m)
    lim = mode_limit(k, m, c)
    assert _verlet_amplitude(k, m, c, 0.97 * lim) < 10.0
    assert _verlet_amplitude(k, m, c, 1.03 * lim) > 1e3


def test_spin_lowers_the_limit_and_damping_lowers_it_further():
    k, m = 8000.0, 3.5e-3
    undamped = mode_limit(k, m, 0.0)
    assert undamped == pytest.approx(2.0 / math.sqrt(k / m))
    assert mode_limit(k, m, 0.0, mobility=3.5) == pytest.approx(undamped / math.sqrt(3.5))
    assert mode_limit(k, m, 2.0 * 1.16 * math.sqrt(k * m / 3.5), mobility=3.5) < 0.4 * undamped


def test_the_default_dt_is_about_half_the_limit_during_the_lift(scene07, fresh):
    """At 1.0 s of the wave the film presses on the effector: the tangential-spin mode limits dt to
    ~2e-4 s (1.25e-4 s already amplifies rounding into mm of sideways drift, 2e-4 s lets the parcel
    drift off); the normal mode allows ~2.5x more."""
    s = fresh(scene07)
    run_wave(s, ScriptedWave(), 1.0)
    lim = critical_time_step(s)
    assert 1.5e-4 < lim["tangential_spin"] < 3e-4
    assert lim["normal"] > 2.0 * lim["tangential_spin"]
    assert s.params.dt_s <= 0.6 * lim["tangential_spin"]
