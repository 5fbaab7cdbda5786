"""Why the PSM twin's time step cannot simply be doubled: the stability limit of its stiffest
damped mode, from the contacts of a running scene.

    .venv/bin/python -m dem.scenes.psm_stability          # the limit along the scripted wave

Velocity Verlet with a velocity-dependent force (damping taken at the half step) is stable for
a mode of angular frequency w and damping ratio z when w dt < 2 (sqrt(z^2 + 1) - z). The film
spheres are light (3.5 g at 50 mm) and touch the parcel and the effector through Hertz-Mindlin
contacts whose damping follows Table 4.2's restitution e = 0.055 (beta = 0.68). Sliding a sphere
along a contact also spins it, so the tangential spring acts on the mobility 1/m + r^2/I = 3.5/m:
w_t = sqrt(3.5 k_t / m), and its damping ratio (gamma_t with m* = m) is z_t = 1.16, overdamped.
That mode, not the bonds or the normal contact, sets the limit: ~2e-4 s at the overlaps of the
transport (0.1-0.5 mm), where 2e-4 s makes the parcel drift off sideways and 1.25e-4 s already
amplifies rounding errors into millimetres of sideways drift (python -m dem.scenes.psm_margin --dt).
"""

from __future__ import annotations

import math

import numpy as np

from dem.kernels.rigid import sphere_convex_mesh, sphere_rounded_box
from dem.materials import P_BETA, P_ESTAR, P_GSTAR
from dem.scenes.psm import EFFECTOR, FILM, PARCEL, PsmScene

SQRT_5_6 = math.sqrt(5.0 / 6.0)


def mode_limit(stiffness_n_m: float, mass_kg: float, damping_n_s_m: float, mobility: float = 1.0) -> float:
    """Largest stable dt (s) of velocity Verlet for one damped mode: spring k acting on an
    effective mass m / mobility with damping c (the damping ratio uses the same mass)."""
    m = mass_kg / mobility
    w = math.sqrt(stiffness_n_m / m)
    z = damping_n_s_m / (2.0 * math.sqrt(stiffness_n_m * m))
    return 2.0 * (math.sqrt(z * z + 1.0) - z) / w


def contact_limits(delta_m: float, reff_m: float, meff_kg: float, radius_m: float, inertia_kg_m2: float,
                   pair: np.ndarray) -> tuple[float, float]:
    """(normal, tangential-with-spin) dt limits (s) of one Hertz-Mindlin contact of overlap delta
    (the contact law's S_n = 2 E* sqrt(R* d), k_t = 8 G* sqrt(R* d), gamma = 2 sqrt(5/6) beta
    sqrt(S m*))."""
    root = math.sqrt(reff_m * delta_m)
    s_n, k_t = 2.0 * pair[P_ESTAR] * root, 8.0 * pair[P_GSTAR] * root
    c = 2.0 * SQRT_5_6 * abs(pair[P_BETA])
    spin = 1.0 + meff_kg * radius_m**2 / inertia_kg_m2  # 1/m + r^2/I, in units of 1/m
    return (mode_limit(s_n, meff_kg, c * math.sqrt(s_n * meff_kg)),
            mode_limit(k_t, meff_kg, c * math.sqrt(k_t * meff_kg), spin))


def critical_time_step(scene: PsmScene) -> dict[str, float]:
    """The smallest dt limit (s) over the scene's current film-parcel and film-effector contacts,
    per mode; inf where nothing touches."""
    out = {"normal": math.inf, "tangential_spin": math.inf}
    q = scene.parcels
    for a in range(scene.n_film):
        r, m, inertia = scene.radius[a], scene.mass[a], scene.inertia[a]
        found = []
        for i in range(len(scene.mpos)):
            d = sphere_convex_mesh(*scene.x[a], r, scene.tri[i], scene.fnormal[i])[0]
            if d > 0:
                found.append((d, r, m, scene.table[FILM, EFFECTOR]))
        for b in range(len(q)):
            d, _, _, _, rc = sphere_rounded_box(*scene.x[a], r, *q.pos[b], *q.quat[b], *q.core[b],
                                                q.rounding[b])
            if d > 0:
                reff = r if rc == math.inf else r * rc / (r + rc)
                found.append((d, reff, m * q.mass[b] / (m + q.mass[b]), scene.table[FILM, PARCEL]))
        for d, reff, meff, pair in found:
            lim_n, lim_t = contact_limits(d, reff, meff, r, inertia, pair)
            out["normal"] = min(out["normal"], lim_n)
            out["tangential_spin"] = min(out["tangential_spin"], lim_t)
    return out


def main() -> None:
    from dem.scenes.psm import PsmParams
    from dem.scenes.psm_wave import ScriptedWave, run_wave

    scene = PsmScene.build(PsmParams())
    dt = scene.params.dt_s
    print(f"dt = {dt:g} s; limits of the stiffest contact modes along the scripted wave:")
    worst = math.inf

    def observe(t: float, s: PsmScene) -> None:
        nonlocal worst
        if round(t / 0.02) % 25 == 0:  # every 0.5 s
            lim = critical_time_step(s)
            worst = min(worst, lim["tangential_spin"])
            print(f"t = {t:3.1f} s: normal {lim['normal']:.2e} s, tangential + spin "
                  f"{lim['tangential_spin']:.2e} s (dt / limit = {dt / lim['tangential_spin']:.2f})")

    run_wave(scene, ScriptedWave(), 7.0, observe=observe)
    print(f"STABILITY dt_s={dt:g} dt_limit_s={worst:.3g} ratio={dt / worst:.2f}")


if __name__ == "__main__":
    main()
