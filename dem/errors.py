"""Errors of the DEM engine (it imports nothing of cosim)."""


class DemError(Exception):
    """Root of every error the DEM engine raises on purpose."""
