"""The transport check (4.4.4, Fig. 4.7): the physics acceptance of the PSM twin.

    stroke  ___/‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾    effector: parked under the film near its front edge (x = 0.15 m),
    slide   ‾‾‾‾‾\\_______  2.8 m    lifted to the transport height, then slid forward; it holds at
            0   1.5 s               2.8 m and the parcel slides on to ~3.3 m

The short variants run in ``make test``; the full 8 s runs are ``slow``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dem.bodies import _matrix
from dem.scenes.psm import PsmParams, PsmScene
from dem.scenes.psm_margin import cases, run_case
from dem.scenes.psm_wave import ScriptedWave, run_wave

WAVE = ScriptedWave()  # 0.15 m start, 0.55 m stroke at 0.36 m/s, slide at 0.5 m/s to 2.8 m


def parcel_lowest_z(s: PsmScene) -> float:
    """Z of the parcel's lowest corner (m)."""
    half = s.parcels.core[0] + s.parcels.rounding[0]
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * half
    return float((corners @ _matrix(s.parcels.quat[0]).T + s.parcels.pos[0])[:, 2].min())


def on_film(s: PsmScene) -> bool:
    """The parcel rides on the film: its centre lies within the simulated section across (|y| below
    the half-width) and its lowest corner is no lower than one sphere below the film's lowest sphere
    (a parcel that rolled off sideways or fell through fails one of the two)."""
    inside = abs(float(s.parcels.pos[0, 1])) < 0.5 * s.params.film_width_m
    above = parcel_lowest_z(s) > float(s.x[:, 2].min()) - s.params.particle_diameter_m
    return inside and above


class Track:
    """Records parcel x, y, z, effector x, the parcel's tilt and whether it is on the film after
    every command step."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.parcel_x: list[float] = []
        self.parcel_y: list[float] = []
        self.parcel_z: list[float] = []
        self.effector_x: list[float] = []
        self.tilt: list[float] = []
        self.on_film: list[bool] = []

    def __call__(self, t: float, s: PsmScene) -> None:
        self.t.append(t)
        self.parcel_x.append(float(s.parcels.pos[0, 0]))
        self.parcel_y.append(float(s.parcels.pos[0, 1]))
        self.parcel_z.append(float(s.parcels.pos[0, 2]))
        self.effector_x.append(float(s.mpos[0, 0]))
        up = _matrix(s.parcels.quat[0])[:, 2]
        self.tilt.append(float(np.degrees(np.arccos(np.clip(up[2], -1, 1)))))
        self.on_film.append(on_film(s))

    def time_past(self, x_m: float) -> float | None:
        """First time (s) the parcel's centre passed x_m while riding on the film (None if never:
        a parcel that fell off the section does not count, wherever it falls)."""
        for t, x, ok in zip(self.t, self.parcel_x, self.on_film, strict=True):
            if x > x_m and ok:
                return t
        return None

    def assert_stayed_on(self, edge_m: float) -> None:
        """On the film all the way: never left it, never sank more than 0.8 m below the edges."""
        assert all(self.on_film), f"the parcel left the film at t = {self.t[self.on_film.index(False)]:.2f} s"
        assert min(self.parcel_z) > edge_m - 0.8, f"the parcel fell to z = {min(self.parcel_z):.3f} m"


def test_no_wave_parcel_drifts_less_than_5_mm_in_5_s(scene07, fresh):
    s = fresh(scene07)
    p0 = s.parcels.pos[0].copy()
    for _ in range(50):
        s.advance(0.1)
    drift = np.linalg.norm(s.parcels.pos[0] - p0)
    assert drift < 5e-3
    assert np.abs(s.parcels.vel[0]).max() < 1e-3
    assert s.time == pytest.approx(5.0)


def test_heavier_parcel_sinks_deeper(scene07, scene3kg):
    """Fig. 4.7: the 3 kg parcel presses the film deeper than the 0.7 kg one."""
    edge = scene07.params.film_edge_height_m
    sink07 = edge - parcel_lowest_z(scene07)
    sink3 = edge - parcel_lowest_z(scene3kg)
    assert sink3 > sink07 + 0.05
    # the film under it carries the weight: the contact force balances gravity at rest
    for s in (scene07, scene3kg):
        s.prime()
        support = s.parcels.force[0, 2] - s.parcels.mass[0] * s.gravity[2]
        assert support == pytest.approx(s.parcels.mass[0] * 9.81, rel=0.02)


def test_wave_carries_the_parcel_forward_short(scene07, fresh):
    """The first 5 s of the scripted wave: lifted behind the parcel, the wave pushes it ahead."""
    s = fresh(scene07)
    track = Track()
    run_wave(s, WAVE, 5.0, observe=track)
    px, ex = np.array(track.parcel_x), np.array(track.effector_x)
    assert px[-1] - px[0] > 0.6  # carried more than half a metre
    assert np.all(px > ex + 0.1)  # always ahead of the wave, never overtaken
    assert max(track.tilt) < 60.0  # surfing down the wave's front, not tumbling
    track.assert_stayed_on(s.params.film_edge_height_m)


@pytest.mark.slow
def test_wave_carries_the_parcel_past_3000_mm_in_5_to_8_s(scene07, fresh):
    s = fresh(scene07)
    track = Track()
    run_wave(s, WAVE, 8.0, observe=track)
    t_past = track.time_past(3.0)
    assert t_past is not None and 5.0 <= t_past <= 8.0
    assert track.parcel_x[-1] > 3.0  # delivered, not rolled back
    track.assert_stayed_on(s.params.film_edge_height_m)


@pytest.mark.slow
def test_coarser_film_keeps_the_behaviour(scene07, fresh):
    """The same wave on a film of 40 mm spheres (1800 instead of 1152) carries the parcel past 3000 mm
    within the 5-8 s window, within 0.5 s of the default 50 mm film."""
    times = []
    for s in (fresh(scene07), PsmScene.build(replace(PsmParams(), particle_diameter_m=0.04))):
        track = Track()
        run_wave(s, WAVE, 8.0, observe=track)
        times.append(track.time_past(3.0))
        assert times[-1] is not None and 5.0 <= times[-1] <= 8.0
        track.assert_stayed_on(s.params.film_edge_height_m)
    assert abs(times[1] - times[0]) < 0.5


@pytest.mark.slow
def test_a_lower_wave_carries_the_parcel_less_far(scene07, fresh):
    """Fig. 4.7: the wave's height sets the slope the parcel surfs down. At 0.40 m instead of
    0.55 m the wave overtakes the 0.7 kg parcel on the way and leaves it short of 3000 mm."""
    moved = {}
    for stroke in (0.40, 0.55):
        s = fresh(scene07)
        track = Track()
        run_wave(s, replace(WAVE, stroke_m=stroke), 8.0, observe=track)
        moved[stroke] = (track.parcel_x[-1] - track.parcel_x[0], track.time_past(3.0))
    assert moved[0.40][1] is None and moved[0.55][1] is not None
    assert moved[0.40][0] < 0.7 * moved[0.55][0]
    assert moved[0.40][0] > 0.3  # a lower wave still moves it, just not as far


MARGIN_CASES = cases(PsmParams(), WAVE, edge_m=0.02, parcel_x_m=0.05, stroke_m=0.03, parcel_y_m=0.01)[1:]


@pytest.mark.slow
@pytest.mark.parametrize("name, params, wave", MARGIN_CASES, ids=[c[0] for c in MARGIN_CASES])
def test_the_default_setting_has_margin(name, params, wave):
    """Edges 20 mm higher or lower, the parcel 50 mm further back or forward or 10 mm off the middle
    across, the wave 30 mm lower:
    the wave still carries the parcel past 3000 mm in 5-8 s on the film (python -m
    dem.scenes.psm_margin prints the same table, with the parked effector's clearance)."""
    r = run_case(name, params, wave)
    assert r.t_past_3m_s is not None and 5.0 <= r.t_past_3m_s <= 8.0, r
    assert r.x_end_m > 3.0 and r.stayed_on, r
