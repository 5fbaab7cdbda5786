"""The drum's end plates (dem.scenes.rotating_drum): their own material type, their friction
holds the bed up at the faces (docs/calibration.md, section 2b), the 'middle' reading."""

from __future__ import annotations

from dataclasses import replace

import pytest

from dem.calibration_materials import table_5_1
from dem.errors import DemError
from dem.scenes.rotating_drum import RotatingDrum, RotatingDrumConfig

PARAMS = {"cof": 0.3, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0}
SMALL = RotatingDrumConfig(diameter_m=0.15, length_m=0.04, spin_up_s=1.0, snapshots=3, snapshot_every_s=0.1,
                           bed_only=True, wall_cohesion=False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    cache = tmp_path_factory.mktemp("drum")
    bulk = table_5_1("plastic_granulate").with_density(1185.0)
    out = {}
    for name, cfg in {"painted": SMALL, "frictionless": replace(SMALL, face_cof=0.0, face_corf=0.0)}.items():
        drum = RotatingDrum(bulk, cfg, cache)
        out[name] = drum.evaluate_detail(PARAMS)
        out[name + "_drum"] = drum
    return out


def test_end_plates_have_their_own_type_and_both_configs_share_one_fill(runs):
    a, b = runs["painted_drum"], runs["frictionless_drum"]
    assert a.path == b.path  # the plates' friction is set per evaluation, not filled in
    sim = a.fill()
    faces = [g for g in sim.geometries if g.name.startswith("face_")]
    assert {sim.materials.types[g.material_type].name for g in faces} == {"end_plate"}
    drum = next(g for g in sim.geometries if g.name == "drum")
    assert sim.materials.types[drum.material_type].name == "painted"


def test_friction_of_the_end_plates_holds_the_bed_up_at_the_faces(runs):
    painted, free = runs["painted"]["faces"], runs["frictionless"]["faces"]
    assert 10.0 < free < 60.0 and 10.0 < painted < 60.0
    assert painted > free + 3.0  # measured: about 7 deg in 60 mm drums (docs/calibration.md)


def test_the_middle_reading_is_a_surface_angle_too(runs):
    for name in ("painted", "frictionless"):
        r = runs[name]
        assert len(r["middle_snapshots"]) == 3
        assert 10.0 < r["middle"] < 60.0


def test_an_unknown_reading_is_named():
    drum = RotatingDrum(table_5_1("plastic_granulate"), replace(SMALL, measure="centre"))
    with pytest.raises(DemError, match="measure='centre'"):
        drum.evaluate(PARAMS)


def test_other_readings_every_few_snapshots_leave_the_live_reading_as_it_is(runs):
    """others_every=3 (the live drum takes only its own reading at every snapshot): the same faces
    angles bit for bit, the other readings at every third snapshot only."""
    drum = runs["painted_drum"]
    sparse = RotatingDrum(drum.bulk, replace(SMALL, others_every=3), drum.path.parent)
    assert sparse.path == drum.path  # the same fill
    got = sparse.evaluate_detail(PARAMS)
    full = runs["painted"]
    assert got["faces_snapshots"] == full["faces_snapshots"] and got["faces"] == full["faces"]
    assert got["middle_snapshots"] == full["middle_snapshots"][2:3]
    with pytest.raises(DemError, match="others_every=0"):
        RotatingDrum(drum.bulk, replace(SMALL, others_every=0), drum.path.parent).evaluate(PARAMS)


def test_the_live_particle_density_is_adjusted_in_the_60_mm_bed(monkeypatch, tmp_path):
    """The live static scene fills 120 mm but adjusts the density in the 60 mm bed of sessions 3-5."""
    from dem.scenes import lifting_cylinder as lc

    seen = []

    def fake_fill(self):
        seen.append((self.cfg.fill_height_m, self.cfg.heaps))
        self.bulk_density = self.bulk.bulk_density  # on target: no second fill
        return None

    monkeypatch.setattr(lc.LiftingCylinder, "fill", fake_fill)
    cfg = lc.live_config("plastic_granulate")
    assert cfg.fill_height_m == pytest.approx(0.12) and cfg.heaps == 2 and cfg.measure == "outline"
    bulk, measured = lc.adjust_density(table_5_1("plastic_granulate"), cfg, tmp_path)
    assert seen == [(0.06, 1)] and measured == [bulk.bulk_density]
    # the key of the heaps' fill is not changed by where the density was adjusted
    assert lc.LiftingCylinder(bulk, cfg, tmp_path).path == \
        lc.LiftingCylinder(bulk, replace(cfg, density_fill_height_m=0.0), tmp_path).path
