"""Bonded particles: the parallel-bond model of reference 3.4.2 (eqs 3.49-3.58).

``BondSet`` is an Interaction (dem/interaction.py): attached to a Simulation it adds the bond
forces of the current step. ``BondedSpheres`` runs bonded spheres on their own (no sphere
contacts), many steps per call: the tests and the PSM film use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dem.errors import DemError
from dem.interaction import Interaction
from dem.kernels.bonds import NHIST, bond_coefficients, bond_forces, bond_pairs_within, bond_params
from dem.kernels.bonds_stepper import bonded_forces, run_bonded

if TYPE_CHECKING:
    from dem.simulation import Simulation

MAX_BONDS_PER_PARTICLE = 5  # the reference's film (4.2.3)


@dataclass(frozen=True)
class BondModel:
    """Constants of one bond type (Table 4.3 for the PSM film)."""

    radius_m: float = 2.5e-3
    """Bond cylinder radius r_b (m); Table 4.3: bond diameter 5 mm."""
    youngs_modulus_pa: float = 4e5
    """Bond Young's modulus Y (Pa), K_n = Y / l_b (eq 3.57)."""
    shear_modulus_pa: float = 1e5
    """Bond shear modulus G (Pa), K_t = G / l_b."""
    damping: float = 0.0
    """Local bond damping coefficient beta_b (eqs 3.49-3.52), 1.0 = critical for the pair."""
    breakable: bool = False
    """Whether bonds break when sigma or tau exceeds the strengths below."""
    normal_strength_pa: float = math.inf
    """Tensile strength sigma_c (Pa): F_n/A + |M_t| r_b / I."""
    shear_strength_pa: float = math.inf
    """Shear strength tau_c (Pa): |F_t|/A + |M_n| r_b / I_p."""

    def check(self, where: str = "BondModel") -> None:
        problems = []
        for name in ("radius_m", "youngs_modulus_pa", "shear_modulus_pa"):
            if not getattr(self, name) > 0:
                problems.append(f"{where}.{name}={getattr(self, name)} must be > 0")
        if not self.damping >= 0:
            problems.append(f"{where}.damping={self.damping} must be >= 0")
        if problems:
            raise DemError("; ".join(problems))

    def packed(self) -> np.ndarray:
        return bond_params(self.radius_m, self.youngs_modulus_pa, self.shear_modulus_pa, self.damping,
                           self.normal_strength_pa, self.shear_strength_pa, self.breakable)


class BondSet(Interaction):
    """A set of parallel bonds between particle pairs, with their incremental history."""

    name = "bonds"

    def __init__(self, pairs: np.ndarray, rest_length_m: np.ndarray, model: BondModel):
        model.check()
        pairs = np.ascontiguousarray(pairs, dtype=np.int32).reshape(-1, 2)
        if len(pairs) and np.any(pairs[:, 0] == pairs[:, 1]):
            raise DemError("BondSet: a bond joins a particle to itself; pairs must be distinct")
        counts = np.bincount(pairs.ravel(), minlength=1) if len(pairs) else np.zeros(1, int)
        if counts.max() > MAX_BONDS_PER_PARTICLE:
            worst = int(np.argmax(counts))
            raise DemError(f"BondSet: particle {worst} has {counts.max()} bonds; at most "
                           f"{MAX_BONDS_PER_PARTICLE} per particle (reference 4.2.3)")
        self.pairs = pairs
        self.rest = np.ascontiguousarray(rest_length_m, dtype=np.float64)
        self.model = model
        self.params = model.packed()
        self.hist = np.zeros((len(pairs), NHIST))
        self.broken = np.zeros(len(pairs), np.uint8)
        self._coef: np.ndarray | None = None
        self._coef_key: tuple | None = None

    def coefficients(self, mass: np.ndarray, inertia: np.ndarray) -> np.ndarray:
        """Per-bond stiffness and damping constants for these particle masses (cached)."""
        key = (len(mass), float(mass.sum()), float(inertia.sum()), len(self.pairs))
        if self._coef is None or key != self._coef_key:
            if len(self.pairs) and self.pairs.max() >= len(mass):
                raise DemError(f"BondSet: bond joins particle {int(self.pairs.max())}, but there are only "
                               f"{len(mass)} particles")
            self._coef = bond_coefficients(mass, inertia, self.pairs, self.rest, self.params)
            self._coef_key = key
        return self._coef

    @classmethod
    def between_neighbours(cls, x: np.ndarray, radius: np.ndarray, model: BondModel,
                           cutoff_factor: float = 1.05, max_bonds: int = 4) -> BondSet:
        """Bond every pair closer than cutoff_factor (r_i + r_j), nearest first, at most
        ``max_bonds`` (<= 5) per particle; rest lengths are the current distances."""
        if not 1 <= max_bonds <= MAX_BONDS_PER_PARTICLE:
            raise DemError(f"BondSet.between_neighbours: max_bonds={max_bonds} must be in 1..5")
        x = np.ascontiguousarray(x, dtype=np.float64)
        radius = np.ascontiguousarray(radius, dtype=np.float64)
        cell = 2.0 * cutoff_factor * float(radius.max())
        pairs = bond_pairs_within(x, radius, cutoff_factor, max_bonds, cell)
        rest = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
        return cls(pairs, rest, model)

    @property
    def n_intact(self) -> int:
        return int(len(self.broken) - self.broken.sum())

    def add_forces(self, sim: Simulation) -> None:
        s = sim.state
        coef = self.coefficients(s.mass, s.inertia)
        bond_forces(s.x, s.v, s.omega, self.pairs, self.rest, coef, self.hist, self.broken,
                    self.params, float(sim.dt), s.force, s.torque)

    def state_dict(self) -> dict[str, Any]:
        return {"pairs": self.pairs.copy(), "rest": self.rest.copy(), "hist": self.hist.copy(),
                "broken": self.broken.copy(), "params": self.params.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.pairs = np.ascontiguousarray(state["pairs"], dtype=np.int32)
        self.rest = np.ascontiguousarray(state["rest"], dtype=np.float64)
        self.hist = np.ascontiguousarray(state["hist"], dtype=np.float64)
        self.broken = np.ascontiguousarray(state["broken"], dtype=np.uint8)
        self.params = np.ascontiguousarray(state["params"], dtype=np.float64)
        self._coef = None


class BondedSpheres:
    """Spheres joined by a BondSet, integrated by velocity Verlet; no sphere-sphere contact.

    Arrays are public and writable: x, v, omega (N, 3) in m, m/s, rad/s; mass (kg), inertia
    (kg m^2); flags (bit 1 = frozen); ext_force (N, 3) N, added every step.
    """

    def __init__(self, x: np.ndarray, radius: np.ndarray, density_kg_m3: float | np.ndarray,
                 bonds: BondSet, dt_s: float, gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 damping_per_s: float = 0.0):
        self.x = np.array(x, dtype=np.float64)
        n = len(self.x)
        self.radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)).copy()
        self.mass = np.broadcast_to(4.0 / 3.0 * np.pi * self.radius**3 * density_kg_m3, (n,)).copy()
        self.inertia = 0.4 * self.mass * self.radius**2
        self.v = np.zeros((n, 3))
        self.omega = np.zeros((n, 3))
        self.flags = np.zeros(n, np.uint8)
        self.ext_force = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.bonds = bonds
        self.dt = float(dt_s)
        self.gravity = tuple(float(g) for g in gravity_m_s2)
        self.damping_per_s = float(damping_per_s)
        self.time = 0.0
        self._primed = False

    def _args(self) -> tuple:
        b = self.bonds
        return (self.x, self.v, self.omega, self.mass, self.inertia, self.flags, self.ext_force,
                b.pairs, b.rest, b.coefficients(self.mass, self.inertia), b.hist, b.broken, b.params,
                *self.gravity, self.damping_per_s, self.dt,
                self.force, self.torque)

    def prime(self) -> None:
        """Compute the forces of the current state (needed after changing x or v by hand)."""
        args = list(self._args())
        args[-3] = 0.0  # dt = 0: evaluate without adding a history increment
        bonded_forces(*args)
        self._primed = True

    def run(self, nsteps: int) -> int:
        """Advance ``nsteps`` time steps; returns the number of bonds broken meanwhile."""
        if not self._primed:
            self.prime()
        nbr = run_bonded(int(nsteps), *self._args())
        self.time += nsteps * self.dt
        return int(nbr)

    def momentum(self) -> tuple[np.ndarray, np.ndarray]:
        """Total linear momentum (kg m/s) and angular momentum about the origin (kg m^2/s)."""
        p = (self.mass[:, None] * self.v).sum(0)
        ang = (np.cross(self.x, self.mass[:, None] * self.v) + self.inertia[:, None] * self.omega).sum(0)
        return p, ang
