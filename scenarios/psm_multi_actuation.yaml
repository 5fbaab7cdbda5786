# PSM multi-actuation transport (reference 4.5.1): two actuator-units start at the ends of the film,
# x = 0.5 m and x = 3.0 m, one parcel at x = 1.3 m. A scripted two-unit wave stands in for the HRL
# agents: unit 2 must get behind the parcel and carry it. A unit at its lowest stroke would lift
# this twin's sagging film (and the parcel) on its way under it, so unit 1 first lifts the film
# behind the parcel, clear of the low unit 2, which comes back to x = 0.95 m; the units then swap
# heights and unit 2's wave carries the parcel past 3.0 m (scenarios/psm_wave.py:relay).
#
#   relay (python) --u1_*--> actuator1 (FMU) --P1, v1, tilt1--+
#                  --u2_*--> actuator2 (FMU) --P2, v2, tilt2--+--> dem (FMU, PSM twin, 2 effectors)
#
# Frames: the actuators' P_z is measured from the floor (z_origin 0), as the scene's; the
# reference's P_z = 500 mm of 4.5.1 is in a frame shifted to the lowest stroke, i.e. stroke 0 here.
name: psm_multi_actuation
description: Two actuator-units, unit 1 opens the way and unit 2 carries the parcel (4.5.1), scripted, 13 s
start_time: 0.0      # s
stop_time: 13.0      # s
step_size: 0.02      # s
algorithm: jacobi
participants:
  - name: relay
    kind: python
    source: psm_wave.py:relay
    options:
      inputs: {}
      outputs: {u1_slide: 0.5, u1_tilt: 0.0, u1_stroke: 0.0, u2_slide: 3.0, u2_tilt: 0.0, u2_stroke: 0.0}
      parameters:             # see psm_wave.relay_setpoints
        x1_start: 0.5         # m, unit 1 (4.5.1: at the front end)
        x2_start: 3.0         # m, unit 2 (at the far end)
        x2_carry: 0.95        # m, unit 2 lifts here, behind the parcel (0.45 m from unit 1)
        x_end: 2.8            # m, unit 2's wave stops here; the parcel slides on past 3.0 m
        stroke_up: 0.55       # m, wave height (full stroke)
        t_lift: 2.0           # s, time to lift 0.55 m (Table 4.1 trapezoid)
        v_back: 1.0           # m/s, unit 2's trip back (Table 4.1 maximum)
        t_back: 3.2           # s allowed for it (2.05 m with the 1 m/s^2 ramps)
        v_wave: 0.5           # m/s
  - name: actuator1
    kind: fmu
    source: ../fmu/actuator_fmu.py
    options: {project_files: [../fmu/fmu_vars.py]}
    parameters: {unit: 1, command_mode: 3, initial_slide: 0.5, initial_tilt: 0.0, initial_stroke: 0.0}
  - name: actuator2
    kind: fmu
    source: ../fmu/actuator_fmu.py
    options: {project_files: [../fmu/fmu_vars.py]}
    parameters: {unit: 2, command_mode: 3, initial_slide: 3.0, initial_tilt: 0.0, initial_stroke: 0.0}
  - name: dem
    kind: fmu
    source: ../fmu/dem_fmu.py
    options: {project_files: [../fmu/dem_scenes.py, ../fmu/fmu_vars.py]}  # they key its build
    parameters: {scene: psm, n_effectors: 2, effector1_x0: 0.5, effector2_x0: 3.0, parcel_x0: 1.3,
                 parcel_mass: 0.7}    # the film: the scene's defaults
connections:
  - {from: relay.u1_slide, to: actuator1.set_slide}
  - {from: relay.u1_tilt, to: actuator1.set_tilt}
  - {from: relay.u1_stroke, to: actuator1.set_stroke}
  - {from: relay.u2_slide, to: actuator2.set_slide}
  - {from: relay.u2_tilt, to: actuator2.set_tilt}
  - {from: relay.u2_stroke, to: actuator2.set_stroke}
  - {from: actuator1.P_x, to: dem.effector1_x}
  - {from: actuator1.P_y, to: dem.effector1_y}
  - {from: actuator1.P_z, to: dem.effector1_z}
  - {from: actuator1.v_x, to: dem.effector1_vx}
  - {from: actuator1.v_y, to: dem.effector1_vy}
  - {from: actuator1.v_z, to: dem.effector1_vz}
  - {from: actuator1.phi_tilt, to: dem.effector1_tilt}
  - {from: actuator1.omega_tilt, to: dem.effector1_omega}
  - {from: actuator2.P_x, to: dem.effector2_x}
  - {from: actuator2.P_y, to: dem.effector2_y}
  - {from: actuator2.P_z, to: dem.effector2_z}
  - {from: actuator2.v_x, to: dem.effector2_vx}
  - {from: actuator2.v_y, to: dem.effector2_vy}
  - {from: actuator2.v_z, to: dem.effector2_vz}
  - {from: actuator2.phi_tilt, to: dem.effector2_tilt}
  - {from: actuator2.omega_tilt, to: dem.effector2_omega}
recording:
  variables: [dem.parcel_x, dem.parcel_y, dem.parcel_z, actuator1.P_x, actuator1.P_z, actuator2.P_x, actuator2.P_z]
  every: 5
  format: csv
