"""Fig. 4.7 (4.2.2): a 3 kg parcel sinks deeper and needs a higher wave than a 0.7 kg one.

    0.45 m wave:  0.7 kg  ___/‾‾‾\\__[]__      surfs ahead of the crest, delivered past 3.0 m
                  3 kg    ___/‾‾‾\\[]          lags in its deeper dip: the crest runs under its
                                               tail and rolls it over (upside down)
    0.55 m wave:  3 kg    delivered past 3.0 m upright

``python -m dem.scenes.psm_fig47`` runs the whole study (strokes 0.25-0.55 m, the variants); the
full-length runs here are ``slow``.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import dem.scenes.psm_fig47 as f47
from dem.scenes.psm import PsmScene


def _run(outcome: str, stroke: float, variant: str = "v", mass: float = 0.7) -> dict:
    return {"variant": variant, "mass_kg": mass, "stroke_m": stroke, "outcome": outcome}


def test_lowest_carried_wave_needs_every_higher_wave_to_carry():
    runs = [_run("overtaken", 0.35), _run("carried", 0.40), _run("rolled", 0.45), _run("carried", 0.50),
            _run("carried", 0.55)]
    assert f47.lowest_carried(runs) == 0.50  # 0.40 carried, but 0.45 did not: not a threshold
    assert f47.lowest_carried(reversed(runs)) == 0.50  # order of the log does not matter
    assert f47.lowest_carried([_run("rolled", 0.55)]) is None
    assert f47.lowest_carried([_run("carried", 0.25), _run("carried", 0.30)]) == 0.25


def test_lowest_text_and_threshold_plot(tmp_path):
    runs = [_run("carried", 0.25), _run("carried", 0.30)]
    assert f47._lowest_txt(f47.lowest_carried(runs), runs) == "<=0.250"  # the lowest tried carried
    runs = [_run("overtaken", 0.25), _run("carried", 0.30)]
    assert f47._lowest_txt(f47.lowest_carried(runs), runs) == "0.300"
    runs = [_run("rolled", 0.25), _run("rolled", 0.55)]
    assert f47._lowest_txt(f47.lowest_carried(runs), runs) == "none<=0.550"
    rows = [{"variant": "default", "mass_kg": m, "lowest_m": low, "lowest_txt": txt}
            for m, low, txt in ((0.7, 0.41, "0.410"), (1.5, 0.25, "<=0.250"), (3.0, None, "none<=0.550"))]
    assert f47.plot_thresholds(rows, tmp_path / "t.png").stat().st_size > 5_000


def test_sweep_resumes_from_its_log_and_refines_the_threshold(tmp_path, monkeypatch):
    """Runs in the log are not run again; a torn last line is skipped; after two carrying strokes in a
    row the higher ones are skipped, and the midpoint below the lowest carrying one is run."""
    log = tmp_path / "runs.jsonl"
    done = [_run("stalled", 0.30, "default"), _run("carried", 0.40, "default")]
    log.write_text("".join(json.dumps(r) + "\n" for r in done) + '{"variant": "def')
    called = []

    def fake_run_one(variant, mass, stroke):
        called.append(stroke)
        return f47.RunResult(variant.name, mass, stroke, "carried" if stroke >= 0.32 else "overtaken", 6.5,
                             3.2, 3.2, 9.0, 0.3, 45.0, 45.0, 10.0)

    monkeypatch.setattr(f47, "run_one", fake_run_one)
    runs = f47.sweep([f47.VARIANTS[0]], (0.7,), (0.30, 0.35, 0.40, 0.45, 0.50), log)
    assert called == [0.35, 0.325]  # 0.30 and 0.40 from the log; 0.45, 0.50 skipped; then the midpoint
    assert f47.lowest_carried([r for r in runs.values()]) == 0.325
    assert len(f47.load_log(log)) == 4  # the new runs were appended, the torn line dropped


def test_the_3kg_parcel_sinks_deeper_into_a_local_pocket(scene07, scene3kg):
    light, heavy = f47.sinking(scene07), f47.sinking(scene3kg)
    assert heavy["sink_below_edges_m"] > light["sink_below_edges_m"] + 0.08
    # the dip is local: the film beside the parcel (the section's outer rows) stays higher
    assert heavy["pocket_m"] > light["pocket_m"] + 0.05
    assert abs(heavy["rest_pitch_deg"] - light["rest_pitch_deg"]) < 5.0  # both rest on the same slope


def test_run_one_stops_nothing_while_the_wave_lifts(scene07):
    """A short start of the wave: still lifting, the parcel has not moved and nothing is decided."""
    v = replace(f47.VARIANTS[0], params=scene07.params)
    r = f47.run_one(v, scene07.params.parcel_mass_kg, 0.45, t_max_s=0.6)
    assert r.outcome == "stalled" and r.t_past_s is None
    assert r.x_end_m == pytest.approx(scene07.params.parcel_x_m, abs=0.05)
    assert r.tilt_max_deg < 25.0 and r.gap_min_m is None  # the slide starts after the lift (1.25 s)


def test_the_heavier_parcel_rides_the_wave_at_a_steeper_angle(tmp_path):
    """4.2.2: "heavier parcels are pushed deeper into the transport film, the resulting angle
    changes". Over the first 4.5 s of the 0.45 m wave the 3 kg parcel's pitch alpha, while the
    effector slides, is clearly steeper than the 0.7 kg one's (measured medians 33 and 25 deg)."""
    fr = f47.frames(f47.VARIANTS[0], 0.45, masses=(0.7, 3.0), times_s=(4.5,))
    median = {}
    for m in ("0.7", "3.0"):
        assert [f["t_s"] for f in fr["masses"][m]] == [0.0, 4.5]
        a = np.array(fr["series"][m])  # t, parcel x, effector x, pitch, tilt
        sliding = a[:, 2] > a[0, 2]
        median[m] = float(np.median(a[sliding, 3]))
        assert a[-1, 1] > 1.8 and np.all(a[:, 1] > a[:, 2])  # carried forward, ahead of the crest
        assert a[:, 4].max() < 90.0  # neither has rolled over yet
    assert median["3.0"] > median["0.7"] + 4.0, median
    png = f47.plot_frames(fr, tmp_path / "fig47.png")
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_a_3kg_parcel_needs_a_higher_wave_than_a_07kg_one():
    """At 0.45 m the 0.7 kg parcel is delivered past 3.0 m while the 3 kg one rolls over; the full
    0.55 m wave delivers the 3 kg parcel upright (the study, docs/figures/fig47.md: the lowest
    delivering wave is 0.41 m for 0.7 kg and 0.48 m for 3 kg on session 2's setting; at 0.45 m the
    same split holds with the edges 20 mm up or down and the parcel 50 mm further on or back)."""
    v = f47.VARIANTS[0]
    assert v.params == f47.STUDY_BASE
    light = f47.run_one(v, 0.7, 0.45)
    assert light.outcome == "carried" and 5.0 <= light.t_past_s <= 8.0, light
    assert light.tilt_max_deg < 70.0 and light.x_end_m > 3.0
    heavy_low = f47.run_one(v, 3.0, 0.45)
    assert heavy_low.outcome == "rolled", heavy_low  # not delivered: it rolled over
    heavy_high = f47.run_one(v, 3.0, 0.55)
    assert heavy_high.outcome == "carried" and 5.0 <= heavy_high.t_past_s <= 8.0, heavy_high
    assert heavy_high.tilt_max_deg < 90.0 and heavy_high.x_end_m > 3.0
    # and it sank deeper at rest
    rest = {m: f47.sinking(PsmScene.build(replace(v.params, parcel_mass_kg=m))) for m in (0.7, 3.0)}
    assert rest[3.0]["sink_below_edges_m"] > rest[0.7]["sink_below_edges_m"] + 0.08
