"""FMI 3.0 variant of the DEM FMU (pythonfmu3): the table and logic of ``fmu/dem_fmu.py`` (imported
from the installed dem-cosim) bound to FMI 3.0 by ``fmu.fmu_vars.Fmi3Binding``, plus array outputs.

Build with ``cosim build-fmus`` (``fmu/build/dem3.fmu``). FMI 3.0 arrays carry a fixed-size
view of the particles: ``surface_x`` / ``surface_z`` (``SURFACE_BINS`` Float64 each), the
highest particle centre per x bin (the PSM film's wave, the heap's outline). Every particle's
position stays on zenoh: an FMI 3.0 array's size is fixed before initialisation, and the particle
count is only known once the scene (or its cached fill) is loaded.
"""

from __future__ import annotations

from pythonfmu3 import Fmi3Slave

from fmu.dem_fmu import DEM_DESCRIPTION, DEM_EXPERIMENT, DEM_FMU_VARIABLES, DemLogic
from fmu.fmu_vars import SURFACE_VARIABLES, Fmi3Binding


class DemFmu3(DemLogic, Fmi3Binding, Fmi3Slave):
    """A DEM digital twin (PSM, lifting cylinder, rotating drum) as an FMI 3.0 co-simulation slave."""

    variables = (*DEM_FMU_VARIABLES, *SURFACE_VARIABLES)
    script = "dem_fmu3.py"
    fmu_description = DEM_DESCRIPTION + ", FMI 3.0"
    fmu_experiment = DEM_EXPERIMENT
