"""dem-cosim: co-simulation of DEM digital twins, soft-PLCs and RL agents over FMI and zenoh."""

__version__ = "0.1.0"
