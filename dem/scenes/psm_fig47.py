"""Fig. 4.7 study: how high a wave each parcel mass needs, and how deep it sinks (reference 4.2.2).

The reference (4.2.2, Fig. 4.7): the wave's height creates an angle alpha under the parcel; past
a certain angle the parcel overcomes its static friction on the film and surfs down the wave's
front, i.e. it is carried forward; "since heavier parcels are pushed deeper into the transport
film, the resulting angle changes", and the wave's height is set per parcel. Issue #4 reads this
as: a 3 kg parcel sinks deeper and needs a higher wave than a 0.7 kg one.

For each variant of the scene (``VARIANTS``) and each parcel mass this runs the scripted wave
(``dem.scenes.psm_wave``) at a grid of strokes and reports the lowest stroke that carries the
parcel past 3.0 m on the film, the sinking depth at rest and the parcel's pitch (the angle alpha
it rides at). Every run is appended to a JSON-lines checkpoint, so a cut sweep resumes.

    .venv/bin/python -m dem.scenes.psm_fig47           # all variants (4 took 16 min at load 10-15)
    .venv/bin/python -m dem.scenes.psm_fig47 --variants default,narrow_0.20
    .venv/bin/python -m dem.scenes.psm_fig47 --plot-only             # table + PNG from the log

Writes ``docs/figures/fig47_runs.jsonl`` (the runs), ``fig47.md`` (the table) and ``fig47.png``
(the film profile under both parcels at rest and during the wave, like Fig. 4.7). Ends with one
line ``FIG47 variant=lowest_0.7/lowest_3 ...``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from dem.bodies import _matrix
from dem.scenes.effector import EffectorShape
from dem.scenes.psm import PsmParams, PsmScene
from dem.scenes.psm_margin import on_film
from dem.scenes.psm_wave import ScriptedWave, run_wave

OUT_DIR = Path("docs/figures")
MASSES_KG = (0.7, 3.0)
STROKES_M = (0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55)
TARGET_X_M = 3.0
T_MAX_S = 9.0  # the 0.55 m wave passes 3.0 m at ~6.8 s; a lower wave slides earlier

# Session 2's default, written out so the study says which setting it used whatever the
# defaults become (another engineer may coarsen the film: /work/coord/s3/psm_defaults.md).
STUDY_BASE = replace(PsmParams(), film_length_m=3.5, film_width_m=0.8, particle_diameter_m=0.05,
                     film_edge_height_m=1.70, slack_fraction=0.02, bond_youngs_modulus_pa=4e5,
                     bond_shear_modulus_pa=1e5, parcel_size_m=(0.4, 0.2, 0.1), parcel_x_m=1.3,
                     parcel_y_m=0.0, effector_x_m=(0.15,), effector_z_m=1.466,
                     effector=EffectorShape((0.10, 0.40, 0.10), 16, 8), dt_s=1e-4)
WAVE = ScriptedWave(start_x_m=0.15, slide_m_s=0.5, end_x_m=2.8)


@dataclass(frozen=True)
class Variant:
    name: str
    params: PsmParams
    """Scene parameters; the parcel mass is set per run."""
    why: str


def _eff(ay: float, ax: float = 0.10) -> EffectorShape:
    return EffectorShape((ax, ay, 0.10), 16, 8)


def _stiff(p: PsmParams, k: float) -> PsmParams:
    return replace(p, bond_youngs_modulus_pa=4e5 * k, bond_shear_modulus_pa=1e5 * k)


B = STUDY_BASE
VARIANTS: tuple[Variant, ...] = (
    Variant("default", B, "session 2's default: ellipsoid spanning the 0.8 m section"),
    Variant("narrow_0.20", replace(B, effector=_eff(0.20)),
            "wheels' radius of action 0.4 m across, under the middle of the 0.8 m section"),
    Variant("parcel_across", replace(B, parcel_size_m=(0.2, 0.4, 0.1)),
            "parcel's long edge along Y as in 4.4.2 (0.2 m along the travel)"),
    Variant("stiff_x10", _stiff(B, 10.0),
            "bond moduli x10: a film that stretches less (1 mm PVC barely stretches)"),
    Variant("narrow_0.12", replace(B, effector=_eff(0.12)), "radius of action 0.24 m across"),
    Variant("slack_0", replace(B, slack_fraction=0.0), "no slack: a tauter film"),
    Variant("slack_4", replace(B, slack_fraction=0.04), "4 % slack: a looser film"),
    Variant("stiff_x10_narrow_0.20", replace(_stiff(B, 10.0), effector=_eff(0.20)),
            "the stiffer film under the narrow effector"),
    Variant("stiff_x10_across", replace(_stiff(B, 10.0), parcel_size_m=(0.2, 0.4, 0.1)),
            "the stiffer film, parcel across (4.4.2)"),
    Variant("round_0.20", replace(B, effector=_eff(0.20, ax=0.20)),
            "a rounder radius of action: 0.4 x 0.4 m"),
    # the default's neighbours (the margin cases of dem.scenes.psm_margin): is the result robust?
    Variant("edges_+20mm", replace(B, film_edge_height_m=1.72), "default, edges 20 mm higher"),
    Variant("edges_-20mm", replace(B, film_edge_height_m=1.68), "default, edges 20 mm lower"),
    Variant("parcel_x_+50mm", replace(B, parcel_x_m=1.35), "default, parcel starts 50 mm further on"),
    Variant("parcel_x_-50mm", replace(B, parcel_x_m=1.25), "default, parcel starts 50 mm further back"),
)


# -- measuring ---------------------------------------------------------------------------------
def parcel_corners(s: PsmScene) -> np.ndarray:
    """The parcel's 8 outer box corners (m)."""
    half = s.parcels.core[0] + s.parcels.rounding[0]
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=np.float64)
    return (signs * half) @ _matrix(s.parcels.quat[0]).T + s.parcels.pos[0]


def pitch_deg(s: PsmScene) -> float:
    """The parcel's tilt about Y (deg), > 0 nose down in +x: the slope alpha it rides on."""
    up = _matrix(s.parcels.quat[0])[:, 2]
    return float(np.degrees(np.arctan2(up[0], up[2])))


def tilt_deg(s: PsmScene) -> float:
    """Angle (deg) between the parcel's up axis and the vertical: > 90 once it has rolled over."""
    up = _matrix(s.parcels.quat[0])[:, 2]
    return float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))


def centre_profile(s: PsmScene) -> tuple[np.ndarray, np.ndarray]:
    """X and Z (m) of the film along the section's middle (the two rows nearest y = 0, averaged)."""
    nx, ny = s.shape
    grid = s.x.reshape(nx, ny, 3)
    rows = np.argsort(np.abs(grid[0, :, 1]))[: 2 if ny > 1 else 1]
    mid = grid[:, rows, :].mean(1)
    return mid[:, 0].copy(), mid[:, 2].copy()


def sinking(s: PsmScene) -> dict[str, float]:
    """At rest: the parcel's lowest corner below the edges, the local pocket (the film's outer rows
    at the parcel's x above that corner) and the rest pitch."""
    nx, ny = s.shape
    grid = s.x.reshape(nx, ny, 3)
    bottom = float(parcel_corners(s)[:, 2].min())
    col = int(np.argmin(np.abs(grid[:, 0, 0] - s.parcels.pos[0, 0])))
    outer = float(grid[col, [0, -1], 2].mean())
    return {"sink_below_edges_m": s.params.film_edge_height_m - bottom, "pocket_m": outer - bottom,
            "rest_pitch_deg": pitch_deg(s), "parcel_z_m": float(s.parcels.pos[0, 2])}


class _Stop(Exception):
    """Raised by the observer to end a run whose outcome is decided."""


@dataclass
class RunResult:
    variant: str
    mass_kg: float
    stroke_m: float
    outcome: str
    """carried (passed 3.0 m on the film and is still beyond it, upright, at the end) | overtaken (the
    crest passed under the parcel) | rolled (tilted past 90 deg: rolled over, not transported) | off
    (left the film) | back (passed 3.0 m, slid back behind it) | stalled (never reached 3.0 m)"""
    t_past_s: float | None
    x_max_m: float
    x_end_m: float
    t_end_s: float
    gap_min_m: float | None
    """Smallest lead of the parcel's centre over the effector in x once it slides (m): how close the
    crest came (it catches a parcel that lags, then runs under it or tips it over)."""
    pitch_max_deg: float
    """Largest forward pitch while the wave was behind the parcel (the angle alpha reached)."""
    tilt_max_deg: float
    """Largest tilt of the parcel's up axis from the vertical over the run."""
    pitch_at_start_deg: float | None
    """Pitch when the parcel first moved faster than 0.05 m/s along x (the static friction gave)."""


def run_one(variant: Variant, mass_kg: float, stroke_m: float, t_max_s: float = T_MAX_S) -> RunResult:
    """The scripted wave at ``stroke_m`` on the variant's scene with a parcel of ``mass_kg``."""
    scene = PsmScene.build(replace(variant.params, parcel_mass_kg=mass_kg))
    wave = replace(WAVE, stroke_m=stroke_m, start_x_m=variant.params.effector_x_m[0])
    st = {"t_past": None, "x_max": -math.inf, "pitch_max": -math.inf, "tilt_max": 0.0, "gap": math.inf,
          "pitch_start": None, "outcome": "stalled", "t": 0.0}

    def observe(t: float, s: PsmScene) -> None:
        st["t"] = t
        px, ex = float(s.parcels.pos[0, 0]), float(s.mpos[0, 0])
        st["x_max"] = max(st["x_max"], px)
        if s.mvel[0, 0] > 0:
            st["gap"] = min(st["gap"], px - ex)
        if ex < px:
            st["pitch_max"] = max(st["pitch_max"], pitch_deg(s))
        st["tilt_max"] = max(st["tilt_max"], tilt_deg(s))
        if st["pitch_start"] is None and s.parcels.vel[0, 0] > 0.05:
            st["pitch_start"] = pitch_deg(s)
        if not on_film(s):
            st["outcome"] = "off"
            raise _Stop
        if st["tilt_max"] > 90.0:
            st["outcome"] = "rolled"
            raise _Stop
        if st["t_past"] is None and px > TARGET_X_M:
            st["t_past"] = t
        if ex > px + 0.05:
            st["outcome"] = "overtaken"
            raise _Stop

    with contextlib.suppress(_Stop):
        run_wave(scene, wave, t_max_s, observe=observe)
    x_end = float(scene.parcels.pos[0, 0])
    if st["outcome"] == "stalled" and st["t_past"] is not None:
        # delivered: past 3.0 m, upright and on the film to the end, resting beyond 3.0 m
        st["outcome"] = "carried" if x_end > TARGET_X_M else "back"
    gap = st["gap"] if math.isfinite(st["gap"]) else None
    return RunResult(variant.name, mass_kg, stroke_m, st["outcome"], st["t_past"], st["x_max"], x_end,
                     st["t"], gap, st["pitch_max"], st["tilt_max"], st["pitch_start"])


# -- the sweep ---------------------------------------------------------------------------------
def _key(variant: str, mass: float, stroke: float) -> str:
    return f"{variant}|{mass:.3f}|{stroke:.4f}"


def load_log(path: Path) -> dict[str, dict]:
    """Runs already in the checkpoint, by (variant, mass, stroke) key; a torn last line is skipped."""
    runs: dict[str, dict] = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            runs[_key(r["variant"], r["mass_kg"], r["stroke_m"])] = r
    return runs


def lowest_carried(runs: Iterable[dict]) -> float | None:
    """The lowest stroke of a (variant, mass) whose every higher run also carried (None if none)."""
    rs = sorted(runs, key=lambda r: r["stroke_m"])
    best = None
    for r in reversed(rs):
        if r["outcome"] != "carried":
            break
        best = r["stroke_m"]
    return best


def sweep(variants: list[Variant], masses: tuple[float, ...], strokes: tuple[float, ...], log: Path,
          refine: bool = True) -> dict[str, dict]:
    """Run each (variant, mass) up the stroke grid until two strokes in a row carry the parcel,
    then (``refine``) the midpoint below the lowest carrying one; resumes from ``log``."""
    from tqdm import tqdm

    runs = load_log(log)
    log.parent.mkdir(parents=True, exist_ok=True)
    if log.is_file() and not log.read_text().endswith("\n"):
        with log.open("a") as f:
            f.write("\n")  # end a line torn by a cut run, so that the next record starts clean
    bar = tqdm(total=len(variants) * len(masses) * len(strokes), desc="fig47 runs", unit="run")

    def do(v: Variant, m: float, s: float) -> dict:
        k = _key(v.name, m, s)
        if k not in runs:
            r = asdict(run_one(v, m, s))
            runs[k] = r
            with log.open("a") as f:
                f.write(json.dumps(r) + "\n")
        bar.set_postfix_str(f"{v.name} {m} kg {s:.3f} m: {runs[k]['outcome']}")
        return runs[k]

    for v in variants:
        for m in masses:
            carried_in_row = 0
            for s in strokes:
                bar.update(1)
                if carried_in_row >= 2:
                    continue
                carried_in_row = carried_in_row + 1 if do(v, m, s)["outcome"] == "carried" else 0
            mine = [r for r in runs.values() if r["variant"] == v.name and r["mass_kg"] == m]
            low = lowest_carried(mine)
            if refine and low is not None and low > min(strokes):
                below = max(r["stroke_m"] for r in mine if r["stroke_m"] < low)
                do(v, m, round(0.5 * (below + low), 4))
    bar.close()
    return runs


# -- reporting ---------------------------------------------------------------------------------
def rest_table(variants: list[Variant], masses: tuple[float, ...],
               runs: dict[str, dict]) -> dict[tuple[str, float], dict]:
    """Sinking at rest of each (variant, mass) that has runs, from the (cached) initialised scenes."""
    have = {(r["variant"], r["mass_kg"]) for r in runs.values()}
    return {(v.name, m): sinking(PsmScene.build(replace(v.params, parcel_mass_kg=m)))
            for v in variants for m in masses if (v.name, m) in have}


def summary(variants: list[Variant], masses: tuple[float, ...], runs: dict[str, dict],
            rest: dict[tuple[str, float], dict]) -> list[dict]:
    rows = []
    for v in variants:
        for m in masses:
            mine = sorted((r for r in runs.values() if r["variant"] == v.name and r["mass_kg"] == m),
                          key=lambda r: r["stroke_m"])
            if not mine:
                continue
            low = lowest_carried(mine)
            at = {r["stroke_m"]: r for r in mine}
            rows.append({"variant": v.name, "mass_kg": m, "lowest_m": low,
                         "lowest_txt": _lowest_txt(low, mine), **rest[(v.name, m)],
                         "runs": " ".join(f"{r['stroke_m']:.3f}:{_short(r)}" for r in mine),
                         "t_past_055": (at.get(0.55) or {}).get("t_past_s"),
                         "pitch_max_deg": max(r["pitch_max_deg"] for r in mine)})
    return rows


def _short(r: dict) -> str:
    if r["outcome"] == "carried":
        return f"{r['t_past_s']:.2f}s"
    return f"{r['outcome'][:4]}@{r['x_max_m']:.2f}"


def write_table(rows: list[dict], variants: list[Variant], path: Path) -> str:
    why = {v.name: v.why for v in variants}
    lines = ["# Fig. 4.7 study (`python -m dem.scenes.psm_fig47`)", "",
             "Setting: `STUDY_BASE` (session 2's default: 3.5 m span, 0.8 m section of 50 mm spheres, edges "
             "1.70 m, 2 % slack, Table 4.3 bonds, 0.4 x 0.2 x 0.1 m parcel at x = 1.3 m, effector ellipsoid "
             "0.10 x 0.40 x 0.10 m parked at x = 0.15 m, dt 1e-4 s) changed as each variant says. Wave: lift "
             "at 0.36 m/s to the stroke, slide at 0.5 m/s to 2.8 m and hold, 9 s. Carried = the parcel's "
             "centre passed 3.0 m on the film and is still beyond it, upright (tilt < 90 deg), at 9 s; "
             "'lowest' = the lowest stroke above which every run carried. Outcomes: over = the crest passed "
             "under the parcel (left behind), roll = tilted past 90 deg (rolled over), stal = short of "
             "3.0 m at 9 s, off = left the section. Pocket = the film's outer rows at the parcel's x above "
             "its lowest corner, at rest.", "",
             "| variant | mass (kg) | sinks below edges (m) | pocket (m) "
             "| lowest wave carrying past 3.0 m (m) | past 3.0 m at 0.55 m (s) "
             "| runs (stroke: time past 3.0 m, or outcome @ farthest x) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        low = r["lowest_txt"]
        t55 = f"{r['t_past_055']:.2f}" if r["t_past_055"] is not None else "-"
        lines.append(f"| {r['variant']} | {r['mass_kg']} | {r['sink_below_edges_m']:.3f} "
                     f"| {r['pocket_m']:.3f} | {low} | {t55} | {r['runs']} |")
    lines.append("")
    lines += [f"- **{n}**: {w}" for n, w in why.items() if any(r["variant"] == n for r in rows)]
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    return text


FRAME_TIMES_S = (2.5, 4.5, 5.8, 6.6)


def frames(variant: Variant, stroke_m: float, masses: tuple[float, ...] = MASSES_KG,
           times_s: tuple[float, ...] = FRAME_TIMES_S) -> dict:
    """The film's middle row, the parcel's corners and the effector at rest and at ``times_s``
    of a ``stroke_m`` wave, for each mass (the data of the Fig. 4.7 PNG)."""
    wave = replace(WAVE, stroke_m=stroke_m, start_x_m=variant.params.effector_x_m[0])
    out: dict = {"variant": variant.name, "stroke_m": stroke_m, "masses": {}}

    def frame(t: float, s: PsmScene) -> dict:
        x, z = centre_profile(s)
        return {"t_s": round(t, 4), "x": x.round(4).tolist(), "z": z.round(4).tolist(),
                "corners": parcel_corners(s).round(4).tolist(), "effector": s.mpos[0].round(4).tolist(),
                "pitch_deg": pitch_deg(s), "tilt_deg": tilt_deg(s)}

    out["series"] = {}
    for m in masses:
        scene = PsmScene.build(replace(variant.params, parcel_mass_kg=m))
        got = [frame(0.0, scene)]
        series: list[list[float]] = []

        def observe(t: float, s: PsmScene, got: list = got, series: list = series) -> None:
            series.append([round(t, 4), round(float(s.parcels.pos[0, 0]), 4), round(float(s.mpos[0, 0]), 4),
                           round(pitch_deg(s), 2), round(tilt_deg(s), 2)])
            if any(abs(t - ts) < 1e-6 for ts in times_s):
                got.append(frame(t, s))

        run_wave(scene, wave, max(times_s) + 1e-3, observe=observe)
        out["masses"][str(m)] = got
        out["series"][str(m)] = series  # t (s), parcel x, effector x (m), pitch, tilt (deg)
    return out


def plot_frames(fr: dict, path: Path, semi_z_m: float = 0.10) -> Path:
    """Fig. 4.7 as a time series: per frame, the film's middle row under each parcel, the parcel's
    side view and the effector's top, with the parcel's pitch (the angle alpha)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    masses = list(fr["masses"])
    n = len(fr["masses"][masses[0]])
    series = fr.get("series", {})
    rows = n + (1 if series else 0)
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.4 * rows), layout="constrained", sharex=True,
                             squeeze=False)
    colours = ("tab:blue", "tab:red", "tab:green", "tab:purple")
    for i in range(n):
        ax = axes[i, 0]
        for m, c in zip(masses, colours, strict=False):
            f = fr["masses"][m][i]
            ax.plot(f["x"], f["z"], "-", color=c, lw=1.2,
                    label=f"{m} kg: pitch {f['pitch_deg']:.0f} deg" + (" (rolled over)" if f["tilt_deg"] > 90
                                                                          else ""))
            _outline(ax, np.array(f["corners"]), c, None)
            if i > 0:
                ax.plot([f["effector"][0]], [f["effector"][2] + semi_z_m], "^", color=c, ms=7)
        t = fr["masses"][masses[0]][i]["t_s"]
        ax.set_title(f"{fr['variant']}, {fr['stroke_m']:.2f} m wave: " + ("at rest" if i == 0 else
                     f"t = {t:.1f} s (^ effector top)"), fontsize=9)
        ax.set_ylabel("z (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    if series:
        ax = axes[n, 0]
        for m, c in zip(masses, colours, strict=False):
            a = np.array(series[m])
            sliding = a[:, 2] > a[0, 2]
            ax.plot(a[sliding, 1], a[sliding, 3], "-", color=c, lw=1, label=f"{m} kg")
        ax.axhline(np.degrees(np.arctan(0.6)), color="k", ls="--", lw=0.8, label="friction angle atan 0.6")
        ax.axhline(90.0, color="grey", ls=":", lw=0.8, label="on its nose")
        ax.set_ylabel("pitch alpha (deg)")
        ax.set_title("the angle alpha the parcel rides at, over its x, while the effector slides", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("x (m): film middle row; parcel centre in the last panel")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_thresholds(rows: list[dict], path: Path) -> Path:
    """The lowest delivering wave over the parcel mass, one line per variant (open marker: at most
    that, the lowest stroke tried already delivered; at 0.6 m: none up to 0.55 m delivered)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.8), layout="constrained")
    names = list(dict.fromkeys(r["variant"] for r in rows))
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, 20))
    for k, name in enumerate(names):
        mine = sorted((r for r in rows if r["variant"] == name), key=lambda r: r["mass_kg"])
        m = [r["mass_kg"] for r in mine]
        y = [r["lowest_m"] if r["lowest_m"] is not None else 0.6 for r in mine]
        main = name == "default"
        c = "k" if main else colours[(2 * k) % 20]
        ax.plot(m, y, "-" if main else "--", color=c, lw=2 if main else 0.9, label=name,
                zorder=3 if main else 2)
        for mi, yi, r in zip(m, y, mine, strict=True):
            ax.plot([mi], [yi], "o", color=c, mfc="white" if r["lowest_txt"].startswith("<=") else c, ms=6,
                    zorder=4)
    ax.axhline(0.55, color="k", ls=":", lw=0.8)
    ax.text(ax.get_xlim()[0], 0.555, " the lift's full stroke", fontsize=7, va="bottom")
    ax.set_xlabel("parcel mass (kg)")
    ax.set_ylabel("lowest wave delivering the parcel past 3.0 m (m)")
    ax.set_title("Fig. 4.7 study: 0.6 = not delivered up to 0.55 m; open = at most this", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _outline(ax, corners: np.ndarray, colour: str, label: str | None) -> None:
    """The parcel's side view: the hull of its corners in x-z."""
    pts = corners[:, [0, 2]]
    c = pts.mean(0)
    ring = pts[np.argsort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))]
    ring = np.vstack([ring, ring[:1]])
    ax.fill(ring[:, 0], ring[:, 1], color=colour, alpha=0.35, label=label)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="all", help="comma-separated names, or 'all': "
                    + ", ".join(v.name for v in VARIANTS))
    ap.add_argument("--masses", default=",".join(str(m) for m in MASSES_KG), help="parcel masses (kg)")
    ap.add_argument("--strokes", default=",".join(str(s) for s in STROKES_M), help="wave heights (m)")
    ap.add_argument("--out", type=Path, default=OUT_DIR, help="directory of the log, table and PNG")
    ap.add_argument("--plot-only", action="store_true", help="table and PNG from the log, no new runs")
    ap.add_argument("--frames", default="default:0.45",
                    help="VARIANT:STROKE drawn in the PNG (run once, kept in fig47_frames.json)")
    args = ap.parse_args()
    by_name = {v.name: v for v in VARIANTS}
    names = list(by_name) if args.variants == "all" else args.variants.split(",")
    unknown = [n for n in names if n not in by_name]
    if unknown:
        ap.error(f"--variants: unknown {unknown}; known: {', '.join(by_name)}")
    variants = [by_name[n] for n in names]
    masses = tuple(float(m) for m in args.masses.split(","))
    strokes = tuple(float(s) for s in args.strokes.split(","))
    log = args.out / "fig47_runs.jsonl"
    t0 = time.perf_counter()
    runs = load_log(log) if args.plot_only else sweep(variants, masses, strokes, log)
    done = [v for v in variants if any(r["variant"] == v.name for r in runs.values())]
    rows = summary(done, masses, runs, rest_table(done, masses, runs))
    print(write_table(rows, done, args.out / "fig47.md"))
    fv, fs = args.frames.split(":")
    fpath = args.out / "fig47_frames.json"
    fr = json.loads(fpath.read_text()) if fpath.is_file() else None
    if not args.plot_only and (fr is None or (fr["variant"], fr["stroke_m"]) != (fv, float(fs))):
        fr = frames(by_name[fv], float(fs), masses)
        fpath.write_text(json.dumps(fr))
    if fr is not None:
        print(f"wrote {plot_frames(fr, args.out / 'fig47.png')}")
    print(f"wrote {plot_thresholds(rows, args.out / 'fig47_threshold.png')}")
    low = {(r["variant"], r["mass_kg"]): r["lowest_txt"] for r in rows}
    parts = [f"{v.name}={'/'.join(low.get((v.name, m), '-') for m in masses)}" for v in done]
    print(f"({time.perf_counter() - t0:.0f} s wall)")
    print("FIG47 " + " ".join(parts))


def _lowest_txt(low: float | None, runs: list[dict]) -> str:
    """'0.412', '<=0.400' when the lowest stroke tried already carried, 'none<=0.550' when none did."""
    top, bottom = max(r["stroke_m"] for r in runs), min(r["stroke_m"] for r in runs)
    if low is None:
        return f"none<={top:.3f}"
    return f"<={low:.3f}" if low <= bottom else f"{low:.3f}"


if __name__ == "__main__":
    main()
