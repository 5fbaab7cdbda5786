"""A numba soft-sphere DEM engine: spheres, clumps, bonds, rigid bodies and moving meshes.

It knows nothing of FMI, PLCs or RL (DESIGN.md: arrows point one way).

    sim = dem.Simulation(dt=1e-5, materials=dem.materials.single())
    sim.add_box((0, 0, 0), (0.1, 0.1, 0.1), "wall")
    sim.add_particles(x, radius=2e-3)
    sim.step(1000); sim.save("bed.npz")
"""

from dem import insertion, materials, timestep
from dem.errors import DemError, DemWarning
from dem.materials import Materials
from dem.simulation import Simulation
from dem.state import BODY_MEMBER, FROZEN, ParticleState

__all__ = ["BODY_MEMBER", "FROZEN", "DemError", "DemWarning", "Materials", "ParticleState", "Simulation",
           "insertion", "materials", "timestep"]
