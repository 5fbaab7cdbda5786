"""The scripted wave and hand-over of the PSM scenarios (scenarios/psm_wave.py), without the DEM.

    wave(t):      stroke up at x_start, then the slide ramps at v_wave to x_end
    handover(t):  unit 1 carries to handover_x, lowers, parks; unit 2 comes back low, lifts, carries on
    relay(t):     unit 1 lifts the film, unit 2 comes back low under it, they swap heights, unit 2 carries
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
sys.path.insert(0, str(SCENARIOS))
from psm_wave import handover_setpoints, relay_setpoints, wave, wave_setpoints  # noqa: E402


def _params(name: str, participant: str) -> dict:
    data = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
    spec = next(p for p in data["participants"] if p["name"] == participant)
    return spec["options"]["parameters"]


def test_wave_lifts_first_then_slides_at_v_wave_to_x_end() -> None:
    p = _params("psm_single_actuation", "wave")
    assert wave_setpoints(0.0, p) == (p["x_start"], p["tilt"], p["stroke_up"])
    assert wave_setpoints(p["t_lift"], p)[0] == p["x_start"]
    assert wave_setpoints(p["t_lift"] + 1.0, p)[0] == pytest.approx(p["x_start"] + p["v_wave"])
    assert wave_setpoints(100.0, p)[0] == p["x_end"]
    assert set(wave(0.5, p)) == {"set_slide", "set_tilt", "set_stroke"}


def test_follow_gap_keeps_the_slide_behind_the_parcel() -> None:
    p = {"x_start": 1.0, "t_lift": 0.0, "v_wave": 1.0, "follow_gap": 0.3, "parcel_x": 1.5}
    assert wave_setpoints(5.0, p)[0] == pytest.approx(1.2)
    assert wave_setpoints(5.0, {**p, "parcel_x": 1.1})[0] == 1.0  # never behind its start
    with pytest.raises(ValueError, match="v_wave"):
        wave_setpoints(0.0, {"v_wave": -1.0})


def test_handover_keeps_the_units_apart_and_lowers_before_passing() -> None:
    p = _params("psm_virtual_commissioning", "hmi")
    t = np.arange(0.0, 13.0, 0.02)
    u1, u2 = zip(*(handover_setpoints(x, p) for x in t), strict=True)
    u1, u2 = np.array(u1), np.array(u2)
    gap = u2[:, 0] - u1[:, 0]
    assert gap.min() >= 0.4  # two effectors of 0.2 m length never touch (setpoints; the axes lag)
    moving_back = np.diff(u2[:, 0]) < 0
    assert np.all(u1[1:][moving_back, 2] == 0.0) and np.all(u2[1:][moving_back, 2] == 0.0)  # both low
    assert u1[0, 2] == p["stroke_up"] and u1[-1, 2] == 0.0 and u2[-1, 2] == p["stroke_up"]
    assert u1[-1, 0] == pytest.approx(p["x1_park"]) and u2[-1, 0] == pytest.approx(p["x_end"])
    assert min(u1[:, 2].min(), u2[:, 2].min()) >= 0.0 and max(u1[:, 2].max(), u2[:, 2].max()) <= 0.55


def test_relay_brings_unit_2_back_low_behind_the_parcel_then_swaps_heights() -> None:
    p = _params("psm_multi_actuation", "relay")
    t = np.arange(0.0, 13.0, 0.02)
    u1, u2 = zip(*(relay_setpoints(x, p) for x in t), strict=True)
    u1, u2 = np.array(u1), np.array(u2)
    assert (u2[:, 0] - u1[:, 0]).min() >= 0.4  # never closer than two effector lengths
    back = np.diff(u2[:, 0]) < -1e-9
    assert back.any() and np.all(u2[1:][back, 2] == 0.0) and np.all(u1[1:][back, 2] == p["stroke_up"])
    assert u2[-1, 0] == pytest.approx(p["x_end"]) and u2[-1, 2] == p["stroke_up"] and u1[-1, 2] == 0.0
    assert np.all(u1[:, 0] == p["x1_start"])  # unit 1 only lifts and lowers
    first_up = t[np.argmax(u2[:, 2] > 0)]
    assert first_up == pytest.approx(p["t_lift"] + p["t_back"], abs=0.03)
