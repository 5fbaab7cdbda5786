"""The disk cache of live evaluations (agents.calibration_live) and the measurements of the live scenes."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from agents.calibration import GRID, CachedEvaluator
from agents.calibration_live import LiveEvaluator, code_version
from dem.calibration_materials import table_5_1
from dem.measure import dynamic_angle_surface, static_angle, static_angle_surface

sys.path.insert(0, str(Path(__file__).parents[1] / "dem"))
from test_measure import R_P, cone_heap, drum_bed  # noqa: E402


@dataclass(frozen=True)
class _Cfg:
    size: float = 1.0


class _Scene:
    """A scene stand-in that counts its runs: the angle is a known function of the parameters."""

    def __init__(self, scale: float, size: float = 1.0):
        self.bulk, self.cfg, self.scale, self.runs = table_5_1("plastic_granulate"), _Cfg(size), scale, 0

    def evaluate(self, p: dict[str, float]) -> float:
        self.runs += 1
        return self.scale * (10.0 + 20.0 * p["cof"] + 5.0 * p["corf"] + 1e-4 * p["cohesion_j_m3"])


def test_a_second_run_reads_the_disk_but_still_counts_its_evaluations(tmp_path):
    states = [(1, 2, 3, 0), (2, 2, 3, 0), (1, 2, 3, 0), (1, 3, 3, 4)]
    first = LiveEvaluator(_Scene(1.0), _Scene(1.2), tmp_path, run_id="a")
    count_a = CachedEvaluator(first)
    got_a = [count_a(s)[0] for s in states]
    assert count_a.calls == 3 and first.simulated == 3 and first.static.runs == 3
    p = GRID.params((1, 3, 3, 4))
    assert got_a[3] == pytest.approx((10 + 20 * p["cof"] + 5 * p["corf"] + 1e-4 * p["cohesion_j_m3"],
                                      1.2 * (10 + 20 * p["cof"] + 5 * p["corf"] + 1e-4 * p["cohesion_j_m3"])))
    second = LiveEvaluator(_Scene(1.0), _Scene(1.2), tmp_path, run_id="b")
    count_b = CachedEvaluator(second)
    got_b = [count_b(s)[0] for s in states]
    assert got_b == got_a
    assert count_b.calls == 3  # a state another run simulated still counts for this run
    assert second.simulated == 0 and second.from_disk == 3 and second.static.runs == 0
    assert len(second) == 3


def test_another_scene_config_or_material_density_is_another_cache(tmp_path):
    a = LiveEvaluator(_Scene(1.0), _Scene(1.0), tmp_path)
    b = LiveEvaluator(_Scene(1.0, size=2.0), _Scene(1.0), tmp_path)
    s = _Scene(1.0)
    s.bulk = s.bulk.with_density(1234.0)
    c = LiveEvaluator(s, _Scene(1.0), tmp_path)
    assert len({a.path, b.path, c.path}) == 3
    a(GRID.params((0, 0, 0, 0)))
    assert b(GRID.params((0, 0, 0, 0))) and b.simulated == 1 and b.from_disk == 0
    assert len(code_version()) == 12 and code_version() == code_version()
    # the version of the engine as this process imported it, not as the shared tree has it later
    import agents.calibration_live as live

    assert a.version == b.version == live.STARTUP_VERSION



def test_the_code_version_follows_an_uncommitted_engine_edit(tmp_path, monkeypatch):
    """An edited engine file (committed or not) gives another code version, so no stale cache hit."""
    import agents.calibration_live as live

    (tmp_path / "kernels").mkdir()
    kernel = tmp_path / "kernels" / "law.py"
    kernel.write_text("K = 1\n")
    (tmp_path / "scene.py").write_text("S = 1\n")
    monkeypatch.setattr(live, "ROOT", tmp_path)
    before = live.code_version(("scene.py",), ("kernels",))
    kernel.write_text("K = 2\n")
    assert live.code_version(("scene.py",), ("kernels",)) != before
    kernel.write_text("K = 1\n")
    assert live.code_version(("scene.py",), ("kernels",)) == before


def test_a_filled_scene_of_another_engine_is_not_reused(monkeypatch):
    """The fill's cache key names the engine: a checkpoint settled by another engine reads other angles."""
    import dem.scenes.lifting_cylinder as lc
    from dem.calibration_materials import table_5_1

    bulk, cfg = table_5_1("plastic_granulate"), lc.live_config("plastic_granulate")
    keys = {}
    for engine in ("engine-a", "engine-b", "engine-a"):
        monkeypatch.setattr(lc, "engine_version", lambda engine=engine: engine)
        keys.setdefault(engine, set()).add(lc.cache_key("lifting_cylinder", bulk, cfg, lc.EVAL_ONLY))
    assert len(keys["engine-a"]) == 1 and keys["engine-a"] != keys["engine-b"]

@pytest.mark.parametrize("angle", [25.7, 36.6, 60.7])
def test_static_angle_on_sixteen_sides_of_a_synthetic_cone(angle):
    x = cone_heap(angle, center=(0.0, 0.0))
    four = static_angle(x, R_P, floor_z=0.0, center_xy=(0.0, 0.0))
    sixteen = static_angle(x, R_P, floor_z=0.0, center_xy=(0.0, 0.0), directions=16)
    assert len(sixteen.sides_deg) == 16 and len(four.sides_deg) == 4
    assert abs(sixteen.angle_deg - angle) < 0.5, sixteen
    surface = static_angle_surface(x, R_P, 0.0, (0.0, 0.0))
    assert abs(surface.angle_deg - angle) < 0.5, surface


def _lopsided_heap(phase: float, n: int = 20000) -> np.ndarray:
    """A heap whose slope varies around it, 30 +- 6 deg with period pi/2 (phase in rad)."""
    rng = np.random.default_rng(3)
    base, top = 0.08, 0.04
    q = rng.uniform([-base, -base, 0.0], [base, base, top], (n, 3))
    phi = np.arctan2(q[:, 1], q[:, 0])
    slope = np.tan(np.radians(30.0 + 6.0 * np.sin(4 * phi + phase)))
    x = q[np.hypot(q[:, 0], q[:, 1]) <= (top - q[:, 2]) / slope]
    x[:, 2] += R_P
    return x


def test_more_sides_scatter_less_on_lopsided_heaps():
    # four sides at right angles all see the same phase of the lopsidedness; 32 sides average it
    four, many = [], []
    for phase in np.linspace(0.0, 0.5 * math.pi, 5, endpoint=False):
        x = _lopsided_heap(phase)
        four.append(static_angle(x, R_P, floor_z=0.0, center_xy=(0.0, 0.0)).angle_deg)
        many.append(static_angle(x, R_P, floor_z=0.0, center_xy=(0.0, 0.0), directions=32).angle_deg)
    assert np.ptp(four) > 2.0, four  # the heaps do differ as seen from four sides
    assert np.ptp(many) < 0.3 * np.ptp(four), (four, many)


@pytest.mark.parametrize("angle", [30.6, 42.8])
def test_dynamic_surface_fit_of_a_synthetic_drum_bed(angle):
    res = dynamic_angle_surface(drum_bed(angle), R_P, (0.0, 0.0, 0.0), 0.105, 0.275)
    assert abs(res.angle_deg - angle) < 0.5 and len(res.sides_deg) == 2


def _wall_coat(drum_r: float = 0.105, length: float = 0.275, n: int = 3000, seed: int = 2) -> np.ndarray:
    """A layer of particles stuck to the drum's upper wall (a cohesive material carried round)."""
    rng = np.random.default_rng(seed)
    phi = rng.uniform(math.radians(40.0), math.radians(140.0), n)
    rad = drum_r - R_P * rng.uniform(1.0, 3.0, n)
    return np.stack([rad * np.cos(phi), rng.uniform(-0.5 * length, 0.5 * length, n), rad * np.sin(phi)], 1)


def test_bed_only_reads_the_bed_under_a_coated_drum_wall():
    from dem.measure import dynamic_angle

    x = np.vstack([drum_bed(35.0), _wall_coat()])
    fooled = dynamic_angle(x, R_P, (0.0, 0.0, 0.0), 0.105, 0.275)
    bed = dynamic_angle(x, R_P, (0.0, 0.0, 0.0), 0.105, 0.275, bed_only=True)
    assert abs(fooled.angle_deg - 35.0) > 5.0, fooled  # the coat's particles are the highest per bin
    assert abs(bed.angle_deg - 35.0) < 0.5, bed


def test_orthogonal_fit_reads_slopes_and_walls_without_bias():
    from dem.measure import orthogonal_slope_angle

    rng = np.random.default_rng(5)
    u = rng.uniform(0.0, 0.05, 300)
    for angle in (10.0, 30.0, 60.0):
        v = math.tan(math.radians(angle)) * u
        # scatter in both coordinates (cell positions and heights), and a few far outliers
        uu, vv = u + rng.normal(0, 2e-3, len(u)), v + rng.normal(0, 2e-3, len(u))
        vv[:6] += 0.03
        assert abs(orthogonal_slope_angle(uu, vv) - angle) < 1.0, angle
    wall = orthogonal_slope_angle(0.046 + rng.normal(0, 1e-3, 100), rng.uniform(0.01, 0.05, 100))
    assert wall > 85.0


def test_concurrent_scenes_give_the_same_angles_with_the_drum_in_a_second_process(tmp_path):
    import os

    serial = LiveEvaluator(_Scene(1.0), _Scene(1.2), tmp_path / "a")
    both = LiveEvaluator(_Scene(1.0), _Scene(1.2), tmp_path / "b", concurrent=True)
    for state in [(1, 2, 3, 0), (4, 0, 7, 2)]:
        p = GRID.params(state)
        assert both(p) == serial(p)
        assert serial.drum_pid == os.getpid() and both.drum_pid not in (0, os.getpid())
    assert both.static.runs == 2 and both.drum.runs == 0  # the drum ran on a copy, in the other process
    assert serial.drum.runs == 2


def test_concurrent_live_scenes_read_what_the_serial_ones_read(tmp_path):
    """Tiny real scenes, two heaps here and the drum in the worker process: every reading is the
    serial evaluation's, bit for bit."""
    from dem.scenes.lifting_cylinder import LiftingCylinder, LiftingCylinderConfig
    from dem.scenes.rotating_drum import RotatingDrum, RotatingDrumConfig

    bulk = table_5_1("plastic_granulate").with_density(1185.0)
    sc = LiftingCylinderConfig(diameter_m=0.06, fill_height_m=0.03, lift_speed_m_s=0.06, settle_s=0.1,
                               fill_settle_s=0.3, measure="outline", heaps=2, wall_cohesion=False)
    dc = RotatingDrumConfig(diameter_m=0.15, length_m=0.03, spin_up_s=0.3, snapshots=2, bed_only=True)
    p = {"cof": 0.3, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0}
    rows = []
    for name, conc in (("serial", False), ("concurrent", True)):
        ev = LiveEvaluator(LiftingCylinder(bulk, sc, tmp_path), RotatingDrum(bulk, dc, tmp_path),
                           tmp_path / name, concurrent=conc)
        angles = ev(p)
        assert 5.0 < angles[0] < 85.0 and 5.0 < angles[1] < 85.0
        rows.append((angles, json.loads(ev.path.read_text().splitlines()[-1])["readings"]))
        assert ev.last_times["static_cpu_s"] > 0 and ev.last_times["drum_cpu_s"] > 0
    assert rows[0] == rows[1]
    assert len(rows[1][1]["static_outline_heaps"]) == 2


def test_a_worker_that_imported_other_code_is_refused(tmp_path, monkeypatch):
    """In a shared tree the engine may be edited while a run goes on: a worker process spawned later
    would run the new engine; its angles are refused, naming why."""
    import agents.calibration_live as live

    monkeypatch.setattr(live, "STARTUP_VERSION", "000000000000")  # as if this process were older
    ev = LiveEvaluator(_Scene(1.0), _Scene(1.2), tmp_path, concurrent=True)
    with pytest.raises(RuntimeError, match="code version .* edited after this run started"):
        ev(GRID.params((1, 2, 3, 0)))
    assert len(ev) == 0  # nothing cached from it
