"""Errors of the DEM engine (it imports nothing of cosim)."""


class DemError(Exception):
    """Root of every error the DEM engine raises on purpose."""


class DemWarning(UserWarning):
    """A setting that runs but is likely wrong (e.g. a time step close to the Rayleigh time)."""
