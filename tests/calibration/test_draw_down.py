"""The draw-down validation scene (dem.scenes.draw_down): material leaves the upper box through
the flap, forms a heap on the platform and spills into the lower box; both angles are measured.
A DEM run of a few minutes on a loaded machine: slow."""

from __future__ import annotations

import math

import pytest

from dem.calibration_materials import table_5_1
from dem.scenes.draw_down import DrawDown, DrawDownConfig


@pytest.mark.slow
def test_draw_down_runs_and_measures_both_angles():
    dd = DrawDown(table_5_1("plastic_granulate"), DrawDownConfig(run_s=1.5))
    out = dd.run({"cof": 0.5, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0})
    n = out["particles"]
    # mass is conserved between the three compartments: some stays, some on the platform, the rest below
    assert 0 < out["left_in_box"] < n and 0 < out["on_platform"] < n
    assert out["left_in_box"] + out["on_platform"] < n
    for key in ("shear_angle_deg", "aor_platform_deg"):
        assert math.isfinite(out[key]) and 5.0 < out[key] < 80.0, out
