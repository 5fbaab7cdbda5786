"""FMI co-simulation units of dem-cosim (pythonfmu slaves) and the actuator kinematics."""
