"""Analytic response surfaces standing in for DEM scenes (deg), smooth and monotone like a bulk:
friction and rolling friction raise both angles, cohesion mostly the static one, restitution
lowers them a little. ``shift`` makes a 'different material' with the same trends."""

from __future__ import annotations

import math

import numpy as np

from agents.calibration import GRID


def surface(params: dict[str, float], shift: float = 0.0) -> tuple[float, float]:
    cof, cor, corf, coh = params["cof"], params["cor"], params["corf"], params["cohesion_j_m3"] / 1e5
    static = 14.0 + 22.0 * math.tanh(2.5 * cof) * (0.55 + 0.45 * corf) + 20.0 * coh - 3.0 * cor + shift
    dynamic = 20.0 + 14.0 * math.tanh(2.0 * cof) + 12.0 * corf + 6.0 * coh - 2.0 * cor + 0.6 * shift
    return static, dynamic


def surface_table(shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    s = np.zeros(GRID.shape)
    d = np.zeros(GRID.shape)
    for k in range(GRID.size):
        idx = GRID.unflat(k)
        s[idx], d[idx] = surface(GRID.params(idx), shift)
    return s, d
