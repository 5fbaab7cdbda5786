"""The bulk materials of Table 5.1 as DEM material sets for the calibration scenes (reference 5.2).

A ``BulkMaterial`` is what is known before calibrating: particle shape and size (after
coarse-graining by ``upscaling``), the bulk density to match, the measured wall friction
(steel floor, painted drum) and the target angles. ``materials(bulk, params)`` builds the
``dem.materials.Materials`` of one calibration state: types 'particle', 'steel', 'painted';
particle-particle pairs get the calibrated (COF, COR, CORF, cohesion); particle-wall pairs the
measured COF of that wall with the calibrated COR, CORF and cohesion.
Young's modulus and Poisson ratio are those of Table 5.2 (5e6 Pa, 0.45). SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from dem.errors import DemError
from dem.materials import TABLE_5_1, TABLE_5_2, Materials

YOUNGS_PA = TABLE_5_2["youngs_modulus_pa"][0]
POISSON = TABLE_5_2["poisson_ratio"][0]
SOLID_FRACTION_GUESS = 0.6  # first guess of the packing, replaced by the cylinder-fill adjustment


@dataclass(frozen=True)
class BulkMaterial:
    """A material to calibrate; radii in m (already coarse-grained), densities kg/m^3, angles deg."""

    name: str
    radius_min_m: float
    radius_max_m: float
    bulk_density: float
    cof_steel: float
    cof_painted: float
    static_deg: float
    dynamic_deg: float
    tolerance_deg: float
    upscaling: float = 1.0
    shape: str = "sphere"
    particle_density: float = 0.0
    """kg/m^3; 0 = not adjusted yet (bulk_density / SOLID_FRACTION_GUESS is used)."""

    @property
    def density(self) -> float:
        return self.particle_density or self.bulk_density / SOLID_FRACTION_GUESS

    def with_density(self, rho: float) -> BulkMaterial:
        return replace(self, particle_density=float(rho))

    def provenance(self) -> dict:
        """What every result records about the material (coarse-graining included)."""
        return {"material": self.name, "upscaling": self.upscaling, "shape": self.shape,
                "radius_m": [self.radius_min_m, self.radius_max_m], "particle_density": self.density,
                "bulk_density_target": self.bulk_density}


def table_5_1(name: str) -> BulkMaterial:
    """The material ``name`` of Table 5.1 (plastic_granulate, wood_pellets, wet_sand)."""
    if name not in TABLE_5_1:
        raise DemError(f"material '{name}' is not in Table 5.1 (choose one of {sorted(TABLE_5_1)})")
    t = TABLE_5_1[name]
    return BulkMaterial(name, t["radius_m"][0], t["radius_m"][1], t["bulk_density"], t["cof_steel"],
                        t["cof_painted"], t["aor_static_deg"], t["aor_dynamic_deg"], t["tolerance_deg"],
                        upscaling=t["upscaling"], shape=t["shape"])


PROXY = BulkMaterial("proxy", 6e-3, 6e-3, 600.0, 0.4, 0.5, 30.0, 35.0, 1.0, upscaling=1.0)
"""The pre-training proxy: equal spheres of 6 mm radius (few particles, cheap), 1000 kg/m^3."""


def materials(bulk: BulkMaterial, params: dict[str, float]) -> Materials:
    """Types particle (0), steel (1), painted (2) with the pair properties of one calibration state."""
    keys = ("cof", "cor", "corf", "cohesion_j_m3")
    missing = [k for k in keys if k not in params]
    if missing:
        raise DemError(f"calibration parameters {params}: missing {missing} (need {list(keys)})")
    cof, cor, corf, coh = (float(params[k]) for k in keys)
    m = Materials(cof, cor, corf, coh)
    m.add_type("particle", YOUNGS_PA, POISSON, bulk.density)
    m.add_type("steel", YOUNGS_PA, POISSON, 7800.0)
    m.add_type("painted", YOUNGS_PA, POISSON, 7800.0)
    m.set_pair("particle", "particle", cof, cor, corf, coh)
    m.set_pair("particle", "steel", bulk.cof_steel, cor, corf, coh)
    m.set_pair("particle", "painted", bulk.cof_painted, cor, corf, coh)
    return m


def apply(sim, bulk: BulkMaterial, params: dict[str, float], wall_cohesion: bool = True) -> None:
    """Set the pair properties of one calibration state on a simulation built with ``materials``.

    ``wall_cohesion=False``: the walls get no cohesion (the calibrated cohesion is the material's
    own; with it on the walls too, a cohesive bed sticks to the lifting cylinder and is carried
    up with it, and coats the whole drum wall, so neither angle can be read)."""
    m = sim.materials
    cof, cor, corf, coh = (float(params[k]) for k in ("cof", "cor", "corf", "cohesion_j_m3"))
    coh_wall = coh if wall_cohesion else 0.0
    m.set_pair("particle", "particle", cof, cor, corf, coh)
    m.set_pair("particle", "steel", bulk.cof_steel, cor, corf, coh_wall)
    m.set_pair("particle", "painted", bulk.cof_painted, cor, corf, coh_wall)
    if any(t.name == "end_plate" for t in m.types):  # the drum's end plates: painted, as the drum
        m.set_pair("particle", "end_plate", bulk.cof_painted, cor, corf, coh_wall)
