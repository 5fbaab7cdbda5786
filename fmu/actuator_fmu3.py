"""FMI 3.0 variant of the actuator FMU (pythonfmu3): the table and logic of ``fmu/actuator_fmu.py``
(imported from the installed dem-cosim), bound to FMI 3.0 by ``fmu.fmu_vars.Fmi3Binding``.

Build with ``cosim build-fmus`` (``fmu/build/actuator3.fmu``).
"""

from __future__ import annotations

from pythonfmu3 import Fmi3Slave

from fmu.actuator_fmu import ACTUATOR_DESCRIPTION, ACTUATOR_EXPERIMENT, ACTUATOR_VARIABLES, ActuatorLogic
from fmu.fmu_vars import Fmi3Binding


class ActuatorFmu3(ActuatorLogic, Fmi3Binding, Fmi3Slave):
    """One PSM actuator-unit (slide, tilt, lift) as an FMI 3.0 co-simulation slave."""

    variables = ACTUATOR_VARIABLES
    script = "actuator_fmu3.py"
    fmu_description = ACTUATOR_DESCRIPTION + ", FMI 3.0"
    fmu_experiment = ACTUATOR_EXPERIMENT
