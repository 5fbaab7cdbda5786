"""How much margin the default PSM setting has: the scripted wave (4.4.4) run on the default scene
and on scenes with the film edges, the parcel's start or the wave's height changed a little.

    .venv/bin/python -m dem.scenes.psm_margin              # the default sweep, ~1-2 min per case
    .venv/bin/python -m dem.scenes.psm_margin --edge 0.03 --parcel-x 0.05 --stroke 0.03
    .venv/bin/python -m dem.scenes.psm_margin --diameter 0.05 --dt 1e-4   # another film or time step

Each case reports when the parcel's centre passed x = 3.0 m while riding on the film (the
transport tests' rule), where it came to rest, and the clearance between the parked effector
and the settled film. Ends with one line ``MARGIN passed=k/n ...``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, replace

from dem.scenes.psm import PsmParams, PsmScene
from dem.scenes.psm_wave import ScriptedWave, run_wave


@dataclass(frozen=True)
class CaseResult:
    name: str
    t_past_3m_s: float | None
    """First time the parcel's centre passed 3.0 m while on the film (s), None if never."""
    x_end_m: float
    """Parcel centre x at the end of the run (m)."""
    y_max_m: float
    """Largest |y| of the parcel centre (m)."""
    clearance_m: float
    """Smallest gap between the parked effector and the settled film (m)."""
    stayed_on: bool


def parked_clearance(scene: PsmScene, i: int = 0) -> float:
    """Smallest gap (m) between the film spheres and effector i's surface (< 0: they overlap)."""
    from dem.kernels.rigid import sphere_convex_mesh

    return float(min(-sphere_convex_mesh(*scene.x[a], scene.radius[a], scene.tri[i], scene.fnormal[i])[0]
                     for a in range(scene.n_film)))


def on_film(scene: PsmScene) -> bool:
    """The parcel's centre lies within the section across and it has not fallen below the film."""
    inside = abs(float(scene.parcels.pos[0, 1])) < 0.5 * scene.params.film_width_m
    lowest_film = float(scene.x[:, 2].min())
    return inside and float(scene.parcels.pos[0, 2]) > lowest_film - scene.params.particle_diameter_m


def run_case(name: str, params: PsmParams, wave: ScriptedWave, seconds: float = 8.0) -> CaseResult:
    """Build (or load) the scene, run the wave, summarise."""
    scene = PsmScene.build(params)
    clearance = parked_clearance(scene)
    t_past: list[float] = []
    ys: list[float] = []
    ok: list[bool] = []

    def observe(t: float, s: PsmScene) -> None:
        ys.append(abs(float(s.parcels.pos[0, 1])))
        ok.append(on_film(s))
        if not t_past and ok[-1] and s.parcels.pos[0, 0] > 3.0:
            t_past.append(t)

    run_wave(scene, wave, seconds, observe=observe)
    return CaseResult(name, t_past[0] if t_past else None, float(scene.parcels.pos[0, 0]), max(ys),
                      clearance, all(ok))


def cases(base: PsmParams, wave: ScriptedWave, edge_m: float, parcel_x_m: float,
          stroke_m: float, parcel_y_m: float = 0.0) -> list[tuple[str, PsmParams, ScriptedWave]]:
    """The default and its neighbours: edges up and down, parcel start back and forth, wave lower,
    and (parcel_y_m > 0) the parcel off the middle across."""
    out = [("default", base, wave)]
    for sign in (+1, -1):
        out.append((f"edges {sign * edge_m * 1e3:+.0f} mm",
                    replace(base, film_edge_height_m=base.film_edge_height_m + sign * edge_m), wave))
    for sign in (+1, -1):
        out.append((f"parcel x {sign * parcel_x_m * 1e3:+.0f} mm",
                    replace(base, parcel_x_m=base.parcel_x_m + sign * parcel_x_m), wave))
    out.append((f"wave {-stroke_m * 1e3:+.0f} mm", base, replace(wave, stroke_m=wave.stroke_m - stroke_m)))
    if parcel_y_m > 0:
        out.append((f"parcel y {parcel_y_m * 1e3:+.0f} mm", replace(base, parcel_y_m=parcel_y_m), wave))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edge", type=float, default=0.02, help="edge height change (m)")
    ap.add_argument("--parcel-x", type=float, default=0.05, help="parcel start change (m)")
    ap.add_argument("--stroke", type=float, default=0.03, help="wave height reduction (m)")
    ap.add_argument("--parcel-y", type=float, default=0.01, help="parcel offset across (m), 0 = no case")
    ap.add_argument("--seconds", type=float, default=8.0, help="simulated seconds per case")
    ap.add_argument("--diameter", type=float, default=None, help="film sphere diameter (m)")
    ap.add_argument("--dt", type=float, default=None, help="time step (s); default PsmParams'")
    ap.add_argument("--width", type=float, default=None, help="simulated film section across (m)")
    args = ap.parse_args()
    from tqdm import tqdm

    base, wave = PsmParams(), ScriptedWave()
    if args.diameter is not None:
        base = replace(base, particle_diameter_m=args.diameter)
    if args.dt is not None:
        base = replace(base, dt_s=args.dt)
    if args.width is not None:
        base = replace(base, film_width_m=args.width)
    print(f"film spheres {base.particle_diameter_m * 1e3:.1f} mm, section {base.film_width_m} m, "
          f"dt {base.dt_s:g} s")
    todo = cases(base, wave, args.edge, args.parcel_x, args.stroke, args.parcel_y)
    results = []
    t0 = time.perf_counter()
    for name, p, w in tqdm(todo, desc="margin cases", unit="case"):
        results.append(run_case(name, p, w, args.seconds))
    print(f"{'case':<18} {'past 3.0 m (s)':>15} {'x end (m)':>10} {'|y| max (m)':>12} "
          f"{'clearance (mm)':>15}  on film")
    for r in results:
        t = f"{r.t_past_3m_s:.2f}" if r.t_past_3m_s is not None else "never"
        print(f"{r.name:<18} {t:>15} {r.x_end_m:>10.3f} {r.y_max_m:>12.3f} {r.clearance_m * 1e3:>15.0f}  "
              f"{r.stayed_on}")
    good = [r for r in results if r.t_past_3m_s is not None and 5.0 <= r.t_past_3m_s <= 8.0
            and r.x_end_m > 3.0 and r.stayed_on]
    print(f"{len(good)} of {len(results)} cases carry the parcel past 3.0 m in 5-8 s on the film and "
          f"leave it there ({time.perf_counter() - t0:.0f} s wall)")
    print(f"MARGIN passed={len(good)}/{len(results)} d_m={base.particle_diameter_m:g} dt_s={base.dt_s:g} "
          f"edge_m={args.edge} parcel_x_m={args.parcel_x} "
          f"stroke_m={args.stroke} parcel_y_m={args.parcel_y} "
          f"min_clearance_mm={min(r.clearance_m for r in results) * 1e3:.0f}")


if __name__ == "__main__":
    main()
