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
