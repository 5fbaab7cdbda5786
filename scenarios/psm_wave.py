"""The scripted peristaltic wave: axis setpoints for one actuator-unit (a stand-in for an agent).

Used as a ``python`` participant (``source: psm_wave.py:wave``) whose outputs drive an
actuator FMU in command mode 3 (axis setpoints), or a PLC's HMI setpoints. The wave of
4.4.4 / Fig. 4.7: the effector waits under the film behind the parcel, lifts to the
transport height, then slides forward and pushes a wave that carries the parcel along::

    stroke  ___/‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾‾
    slide   ‾‾‾‾‾‾‾‾‾\\____ ramp at v_wave up to x_end
            0     t_lift

Parameters (all SI, passed as inputs by the FunctionParticipant): ``x_start`` (m),
``x_end`` (m), ``stroke_up`` (m), ``tilt`` (rad), ``t_lift`` (s), ``v_wave`` (m/s) and
``follow_gap`` (m): when > 0 the slide setpoint never runs further ahead than
``parcel_x - follow_gap`` (input ``parcel_x``, the parcel's x from the DEM), so a slow
parcel is pushed, not overtaken.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

DEFAULTS = {"x_start": 1.05, "x_end": 3.4, "stroke_up": 0.2, "tilt": 0.0, "t_lift": 1.0,
            "v_wave": 0.35, "follow_gap": 0.0}


def wave_setpoints(t: float, p: Mapping[str, float]) -> tuple[float, float, float]:
    """(slide m, tilt rad, stroke m) setpoints at time ``t`` (s) for parameters ``p``."""
    q = {**DEFAULTS, **{k: float(v) for k, v in p.items() if k in DEFAULTS}}
    if q["v_wave"] < 0 or q["t_lift"] < 0:
        raise ValueError(f"psm_wave: v_wave ({q['v_wave']}) and t_lift ({q['t_lift']}) must be >= 0")
    slide = min(q["x_start"] + q["v_wave"] * max(t - q["t_lift"], 0.0), q["x_end"])
    if q["follow_gap"] > 0 and "parcel_x" in p:
        slide = max(q["x_start"], min(slide, float(p["parcel_x"]) - q["follow_gap"]))
    return slide, q["tilt"], q["stroke_up"]


def wave(t: float, inputs: Mapping[str, float]) -> dict[str, float]:
    """FunctionParticipant entry: setpoints for the end of the step at ``t``."""
    slide, tilt, stroke = wave_setpoints(t, inputs)
    return {"set_slide": slide, "set_tilt": tilt, "set_stroke": stroke}


# --- two units: a hand-over (4.5.1) ------------------------------------------------------------

HANDOVER = {"x1_start": 1.0, "x2_start": 3.0, "handover_x": 2.0, "x_end": 3.3, "stroke_up": 0.25,
            "t_lift": 1.0, "v_wave": 0.35, "t_lower": 1.0, "t_swap": 2.5, "x1_park": 0.6}
"""Defaults of ``handover_setpoints`` (m, s, m/s)."""


def _ramp(t: float, t0: float, x0: float, x1: float, v: float) -> float:
    """x0 until t0, then towards x1 at speed v (m/s)."""
    if t <= t0 or v <= 0:
        return x0
    return x0 + math.copysign(min(abs(x1 - x0), v * (t - t0)), x1 - x0)


def handover_setpoints(t: float, p: Mapping[str, float]) -> tuple[tuple[float, float, float], ...]:
    """Axis setpoints ((slide, tilt, stroke) of unit 1, of unit 2) for the scripted hand-over.

    Unit 1 lifts behind the parcel and carries it to ``handover_x``; it then lowers and parks
    at ``x1_park`` while unit 2, low under the film, comes back from ``x2_start`` to where
    unit 1 was, lifts and carries the parcel to ``x_end``. The units never come closer than
    their retreat allows: unit 2 moves back only after unit 1 has lowered.
    """
    q = {**HANDOVER, **{k: float(v) for k, v in p.items() if k in HANDOVER}}
    if q["v_wave"] <= 0:
        raise ValueError(f"psm_wave: v_wave ({q['v_wave']}) must be > 0")
    t1_done = q["t_lift"] + abs(q["handover_x"] - q["x1_start"]) / q["v_wave"]
    t_back = t1_done + q["t_lower"]  # unit 1 is down: both may move under the film
    if t < t_back:
        slide1 = _ramp(t, q["t_lift"], q["x1_start"], q["handover_x"], q["v_wave"])
    else:
        slide1 = _ramp(t, t_back, q["handover_x"], q["x1_park"], 1.0)
    stroke1 = q["stroke_up"] if t < t1_done else 0.0
    t2_lift = t1_done + q["t_swap"]
    slide2 = _ramp(t, t_back, q["x2_start"], q["handover_x"], 1.0)
    if t >= t2_lift + q["t_lift"]:
        slide2 = _ramp(t, t2_lift + q["t_lift"], q["handover_x"], q["x_end"], q["v_wave"])
    stroke2 = q["stroke_up"] if t >= t2_lift else 0.0
    return (slide1, 0.0, stroke1), (slide2, 0.0, stroke2)


def handover(t: float, inputs: Mapping[str, float]) -> dict[str, float]:
    """FunctionParticipant entry: axis setpoints of both units (``u1_*``, ``u2_*``)."""
    (s1, t1, l1), (s2, t2, l2) = handover_setpoints(t, inputs)
    return {"u1_slide": s1, "u1_tilt": t1, "u1_stroke": l1, "u2_slide": s2, "u2_tilt": t2, "u2_stroke": l2}


# --- two units: unit 1 opens the way, unit 2 carries (4.5.1) ----------------------------------

RELAY = {"x1_start": 0.5, "x2_start": 3.0, "x2_carry": 0.95, "x_end": 2.8, "stroke_up": 0.55,
         "t_lift": 2.0, "v_back": 1.0, "t_back": 3.2, "v_wave": 0.5}
"""Defaults of ``relay_setpoints`` (m, s, m/s)."""


def relay_setpoints(t: float, p: Mapping[str, float]) -> tuple[tuple[float, float, float], ...]:
    """Axis setpoints ((slide, tilt, stroke) of unit 1, of unit 2) of a two-unit wave.

    4.5.1: both units start at the ends of the film; the unit that transports must first get
    behind the parcel, passing under it at its lowest stroke. On this twin's sagging film a low
    unit would lift the parcel on its way, so unit 1 first lifts the film behind the parcel
    (``t_lift``), which raises the film under it clear of the low unit 2; unit 2 comes back
    (``v_back``, ``t_back`` s allowed for the trip) to ``x2_carry`` behind the parcel; then
    unit 1 lowers while unit 2 lifts, and unit 2 slides forward at ``v_wave`` to ``x_end``.
    """
    q = {**RELAY, **{k: float(v) for k, v in p.items() if k in RELAY}}
    if q["v_wave"] <= 0 or q["v_back"] <= 0:
        raise ValueError(f"psm_wave: v_wave ({q['v_wave']}) and v_back ({q['v_back']}) must be > 0")
    t_swap = q["t_lift"] + q["t_back"]  # unit 2 is behind the parcel: the units swap heights
    t_go = t_swap + q["t_lift"]  # unit 2 is up: the wave moves on
    slide2 = _ramp(t, q["t_lift"], q["x2_start"], q["x2_carry"], q["v_back"])
    if t >= t_go:
        slide2 = _ramp(t, t_go, q["x2_carry"], q["x_end"], q["v_wave"])
    stroke1 = q["stroke_up"] if t < t_swap else 0.0
    stroke2 = q["stroke_up"] if t >= t_swap else 0.0
    return (q["x1_start"], 0.0, stroke1), (slide2, 0.0, stroke2)


def relay(t: float, inputs: Mapping[str, float]) -> dict[str, float]:
    """FunctionParticipant entry: axis setpoints of both units (``u1_*``, ``u2_*``)."""
    (s1, t1, l1), (s2, t2, l2) = relay_setpoints(t, inputs)
    return {"u1_slide": s1, "u1_tilt": t1, "u1_stroke": l1, "u2_slide": s2, "u2_tilt": t2, "u2_stroke": l2}
