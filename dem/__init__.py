"""A numba soft-sphere DEM engine: spheres, clumps, bonds, rigid bodies and moving meshes.

It knows nothing of FMI, PLCs or RL (DESIGN.md: arrows point one way).
"""
