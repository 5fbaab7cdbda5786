"""The scripted peristaltic wave of the manual transport tests (4.4.4, Fig. 4.7), driving a
PsmScene directly (no co-simulation): the effector waits under the film behind the parcel,
lifts to the transport height at the lift axis' top speed, then slides forward.

Speeds stay within Table 4.1 (lift 360 mm/s, slide 1000 mm/s). With ``follow_gap_m`` > 0
the slide never runs ahead of ``parcel_x - follow_gap_m``: a slow parcel is pushed, not
overtaken (the same rule as scenarios/psm_wave.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from dem.errors import DemError
from dem.scenes.psm import PsmScene


@dataclass(frozen=True)
class ScriptedWave:
    start_x_m: float = 0.15
    """Effector X while it lifts: where it parks (PsmParams.effector_x_m), behind the parcel."""
    stroke_m: float = 0.55
    """Transport height: lift stroke above the lowest position (eq 4.16; at most 0.55 m)."""
    lift_m_s: float = 0.36
    """Lift speed (Table 4.1: 360 mm/s)."""
    slide_m_s: float = 0.5
    """Slide speed (Table 4.1: at most 1000 mm/s)."""
    end_x_m: float = 2.8
    """Where the slide stops and holds: the parcel slides on to ~3.3 m and rests there (further on it
    slides over the frozen edge at 3.5 m and falls off)."""
    follow_gap_m: float = 0.0
    """> 0: never slide past parcel_x - follow_gap_m."""

    def check(self) -> None:
        p = []
        if not 0 <= self.stroke_m <= 0.55:
            p.append(f"stroke_m={self.stroke_m} must be in [0, 0.55] (the lift cylinder's stroke)")
        if not 0 < self.lift_m_s <= 0.36:
            p.append(f"lift_m_s={self.lift_m_s} must be in (0, 0.36] (Table 4.1)")
        if not 0 <= self.slide_m_s <= 1.0:
            p.append(f"slide_m_s={self.slide_m_s} must be in [0, 1.0] (Table 4.1)")
        if p:
            raise DemError("ScriptedWave: " + "; ".join(p))


def run_wave(scene: PsmScene, wave: ScriptedWave, seconds: float, h_s: float = 0.02,
             observe: Callable[[float, PsmScene], None] | None = None, effector: int = 0) -> None:
    """Drive effector ``effector`` along the wave for ``seconds``, commanding every ``h_s`` (s)
    as a co-simulation master would; ``observe(t, scene)`` is called after each command step."""
    wave.check()
    z0 = scene.params.effector_z_m
    t_lift = wave.stroke_m / wave.lift_m_s
    x = wave.start_x_m
    t = 0.0
    n = int(round(seconds / h_s))
    for _ in range(n):
        z = z0 + min(wave.lift_m_s * t, wave.stroke_m)
        vz = wave.lift_m_s if t < t_lift - 1e-12 else 0.0
        vx = 0.0
        if t >= t_lift - 1e-12 and x < wave.end_x_m:
            nxt = min(x + wave.slide_m_s * h_s, wave.end_x_m)
            if wave.follow_gap_m > 0:
                nxt = min(nxt, max(x, float(scene.parcels.pos[0, 0]) - wave.follow_gap_m))
            vx = (nxt - x) / h_s
        scene.set_effector_pose(effector, (x, 0.0, z), (vx, 0.0, vz))
        scene.advance(h_s)
        t += h_s
        x += vx * h_s
        if observe is not None:
            observe(t, scene)
