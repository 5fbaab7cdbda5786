"""Material types and pair properties, as dense arrays ready for kernels.

Per type: Young's modulus E (Pa), Poisson ratio nu, density (kg/m^3). Per pair of types:
coefficient of friction (COF), of restitution (COR), of rolling friction (CORF) and the SJKR
cohesion energy density (J/m^3). A wall is a type too (its density is irrelevant).
The parameter sets of the reference are constants below (Tables 4.2, 5.1, 5.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem.errors import DemError

# Column layout of Materials.pair_table() (T, T, NPAIR), read by the kernels.
P_ESTAR, P_GSTAR, P_BETA, P_MU, P_MUR, P_CED, P_COR, P_SQRT_2E, P_SQRT_8G = range(9)
NPAIR = 9  # the last two: sqrt(2 E*) and sqrt(8 G*), precomputed for the damping terms

# Reference Table 4.2 (PSM): Y = 5e6 Pa, nu = 0.3, e = 0.055, dt = 5e-5 s; COF and CORF per pair.
TABLE_4_2 = {
    "timestep_s": 5e-5, "youngs_modulus_pa": 5e6, "poisson_ratio": 0.3, "cor": 0.055,
    "cof": {("parcel", "parcel"): 0.02, ("parcel", "effector"): 0.02, ("parcel", "film"): 0.6},
    "corf": {("parcel", "parcel"): 0.01, ("parcel", "effector"): 0.05, ("parcel", "film"): 0.9},
}
# Reference Table 5.1: the three calibrated bulk materials (radii in m, bulk density kg/m^3).
TABLE_5_1 = {
    "plastic_granulate": {"shape": "sphere", "upscaling": 1.3, "radius_m": (3.9e-3, 5.2e-3),
                          "bulk_density": 579.03, "cof_steel": 0.383, "cof_painted": 0.624,
                          "aor_static_deg": 25.7, "aor_dynamic_deg": 30.6, "tolerance_deg": 1.0},
    "wood_pellets": {"shape": "multi-sphere", "upscaling": 1.0, "radius_m": (4e-3, 4e-3),
                     "bulk_density": 664.7, "cof_steel": 0.325, "cof_painted": 0.582,
                     "aor_static_deg": 36.6, "aor_dynamic_deg": 42.8, "tolerance_deg": 1.0},
    "wet_sand": {"shape": "sphere", "upscaling": 4.0, "radius_m": (1e-3, 4e-3),
                 "bulk_density": 3104.0, "cof_steel": 0.561, "cof_painted": 0.485,
                 "aor_static_deg": 60.7, "aor_dynamic_deg": 40.0, "tolerance_deg": 3.0},
}
# Reference Table 5.2: the calibration parameter space, (low, high, step) per property.
TABLE_5_2 = {
    "youngs_modulus_pa": (5e6, 5e6, 0.0), "poisson_ratio": (0.45, 0.45, 0.0),
    "cof": (0.0, 1.0, 0.1), "cor": (0.1, 0.8, 0.1), "corf": (0.0, 1.0, 0.1),
    "cohesion_j_m3": (0.0, 1e5, 1e4),
}


@dataclass(frozen=True)
class MaterialType:
    name: str
    youngs_modulus_pa: float
    poisson_ratio: float
    density_kg_m3: float


def cor_beta(e: float) -> float:
    """LIGGGHTS damping factor beta = ln e / sqrt(ln^2 e + pi^2) (negative; 0 for e = 1)."""
    if e >= 1.0:
        return 0.0
    le = math.log(max(e, 1e-12))
    return le / math.sqrt(le * le + math.pi**2)


class Materials:
    """Material types (add_type) and pair properties (set_pair), with defaults for unset pairs."""

    def __init__(self, default_cof: float = 0.5, default_cor: float = 0.5, default_corf: float = 0.0,
                 default_cohesion_j_m3: float = 0.0):
        self.types: list[MaterialType] = []
        self._default = (default_cof, default_cor, default_corf, default_cohesion_j_m3)
        self._pairs: dict[tuple[int, int], tuple[float, float, float, float]] = {}
        self._table: np.ndarray | None = None

    def add_type(self, name: str, youngs_modulus_pa: float, poisson_ratio: float,
                 density_kg_m3: float = 2500.0) -> int:
        """Register a type; returns its index (the ``mtype`` of particles and walls)."""
        problems = []
        if not youngs_modulus_pa > 0:
            problems.append(f"youngs_modulus_pa={youngs_modulus_pa} must be > 0")
        if not -1.0 < poisson_ratio < 0.5:
            problems.append(f"poisson_ratio={poisson_ratio} must be in (-1, 0.5)")
        if not density_kg_m3 > 0:
            problems.append(f"density_kg_m3={density_kg_m3} must be > 0")
        if any(t.name == name for t in self.types):
            problems.append("the name is already used; pick another")
        if problems:
            raise DemError(f"material type '{name}': " + "; ".join(problems))
        self.types.append(MaterialType(name, float(youngs_modulus_pa), float(poisson_ratio),
                                       float(density_kg_m3)))
        self._table = None
        return len(self.types) - 1

    def index(self, name_or_index: str | int) -> int:
        if isinstance(name_or_index, (int, np.integer)):
            if not 0 <= int(name_or_index) < len(self.types):
                raise DemError(f"material type {name_or_index} does not exist "
                               f"({len(self.types)} types: {[t.name for t in self.types]})")
            return int(name_or_index)
        for k, t in enumerate(self.types):
            if t.name == name_or_index:
                return k
        raise DemError(f"no material type named '{name_or_index}' (types: {[t.name for t in self.types]}); "
                       "add it with Materials.add_type")

    def set_pair(self, a: str | int, b: str | int, cof: float | None = None, cor: float | None = None,
                 corf: float | None = None, cohesion_j_m3: float | None = None) -> None:
        """Set the pair properties of types a and b (symmetric); None keeps the current value."""
        i, j = self.index(a), self.index(b)
        cur = self.pair(i, j)
        new = tuple(c if n is None else float(n) for c, n in zip(cur, (cof, cor, corf, cohesion_j_m3),
                                                                   strict=True))
        names = ("cof", "cor", "corf", "cohesion_j_m3")
        bad = [f"{k}={v} must be >= 0" for k, v in zip(names, new, strict=True) if v < 0]
        if not 0.0 < new[1] <= 1.0:
            bad.append(f"cor={new[1]} must be in (0, 1]")
        if bad:
            raise DemError(f"pair ({self.types[i].name}, {self.types[j].name}): " + "; ".join(bad))
        self._pairs[(min(i, j), max(i, j))] = new  # type: ignore[assignment]
        self._table = None

    def pair(self, i: int, j: int) -> tuple[float, float, float, float]:
        """(cof, cor, corf, cohesion_j_m3) of types i and j."""
        return self._pairs.get((min(i, j), max(i, j)), self._default)

    def contact_parameters(self, i: int, j: int) -> np.ndarray:
        """The kernel's parameter row for types (i, j): see the P_* column constants."""
        return self.pair_table()[i, j]

    def pair_table(self) -> np.ndarray:
        """Dense (T, T, NPAIR) float64 table: E*, G*, beta, mu, mu_r, cohesion, e, sqrt(2E*), sqrt(8G*)."""
        if self._table is None:
            n = len(self.types)
            if n == 0:
                raise DemError("no material types: call Materials.add_type before adding particles or walls")
            t = np.zeros((n, n, NPAIR))
            for i, a in enumerate(self.types):
                for j, b in enumerate(self.types):
                    ea, na = a.youngs_modulus_pa, a.poisson_ratio
                    eb, nb = b.youngs_modulus_pa, b.poisson_ratio
                    cof, cor, corf, ced = self.pair(i, j)
                    t[i, j, P_ESTAR] = 1.0 / ((1 - na * na) / ea + (1 - nb * nb) / eb)
                    t[i, j, P_GSTAR] = 1.0 / (2 * (2 - na) * (1 + na) / ea + 2 * (2 - nb) * (1 + nb) / eb)
                    t[i, j, P_BETA] = cor_beta(cor)
                    t[i, j, P_MU], t[i, j, P_MUR], t[i, j, P_CED], t[i, j, P_COR] = cof, corf, ced, cor
                    t[i, j, P_SQRT_2E] = math.sqrt(2.0 * t[i, j, P_ESTAR])
                    t[i, j, P_SQRT_8G] = math.sqrt(8.0 * t[i, j, P_GSTAR])
            self._table = t
        return self._table

    @property
    def density(self) -> np.ndarray:
        return np.array([t.density_kg_m3 for t in self.types])

    def rolling_on(self) -> bool:
        return bool(np.any(self.pair_table()[:, :, P_MUR] > 0))

    def cohesion_on(self) -> bool:
        return bool(np.any(self.pair_table()[:, :, P_CED] > 0))

    def state_dict(self) -> dict:
        return {"types": [t.__dict__ for t in self.types], "default": list(self._default),
                "pairs": [[i, j, *v] for (i, j), v in self._pairs.items()]}

    @classmethod
    def from_state_dict(cls, d: dict) -> Materials:
        m = cls(*d["default"])
        for t in d["types"]:
            m.add_type(t["name"], t["youngs_modulus_pa"], t["poisson_ratio"], t["density_kg_m3"])
        for i, j, *v in d["pairs"]:
            m._pairs[(int(i), int(j))] = tuple(float(x) for x in v)  # type: ignore[assignment]
        return m


def single(youngs_modulus_pa: float = 5e6, poisson_ratio: float = 0.45, density_kg_m3: float = 2500.0,
           cof: float = 0.5, cor: float = 0.5, corf: float = 0.0, cohesion_j_m3: float = 0.0,
           wall: bool = True) -> Materials:
    """One particle type 'particle' (0) and, if ``wall``, a wall type 'wall' (1) with the same pair values."""
    m = Materials(cof, cor, corf, cohesion_j_m3)
    m.add_type("particle", youngs_modulus_pa, poisson_ratio, density_kg_m3)
    if wall:
        m.add_type("wall", youngs_modulus_pa, poisson_ratio, density_kg_m3)
    return m
