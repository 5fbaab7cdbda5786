# PSM single-actuation transport (reference 4.4): one actuator-unit makes a peristaltic wave
# under the film that carries the parcel from x = 1.3 m past 3.0 m. The scripted wave stands in
# for a trained agent (swap `wave` for an `agent` participant driving the accelerations).
#
#   wave (python) --set_slide/tilt/stroke--> actuator (FMU, axis setpoints) --P, v, tilt--> dem (FMU, PSM twin)
#       ^                                                                                      |
#       +------------------------------------- parcel_x ---------------------------------------+
#
# Jacobi coupling: the DEM gets the effector pose at the start of each step and its velocity,
# and moves the effector through the step; the actuator's frame is the scene's (z from the floor).
name: psm_single_actuation
description: One actuator-unit's scripted wave carries the parcel along the film (4.4, 10 s)
start_time: 0.0      # s
stop_time: 10.0      # s
step_size: 0.02      # s, communication step (the DEM runs dt = 1e-4 s inside: 200 sub-steps)
algorithm: jacobi
participants:
  - name: wave
    kind: python
    source: psm_wave.py:wave
    options:
      inputs: {parcel_x: 1.3}                                   # m, from the DEM
      outputs: {set_slide: 0.15, set_tilt: 0.0, set_stroke: 0.0}  # m, rad, m
      parameters:         # the scripted wave of the PSM scene's transport check (dem/scenes/psm_wave.py)
        x_start: 0.15     # m, where the unit parks: the film hangs clear above it (PsmParams.effector_x_m)
        x_end: 2.8        # m, the wave stops and holds here; the parcel slides on and rests at ~3.3 m
        stroke_up: 0.55   # m, the wave's height: the full stroke of the lift cylinder
        tilt: 0.0         # rad
        t_lift: 2.0       # s, the lift axis' trapezoid to 0.55 m (Table 4.1: 0.5 m/s^2, 0.36 m/s)
        v_wave: 0.5       # m/s, slide speed of the wave
        follow_gap: 0.0   # m, > 0: never run ahead of parcel_x - follow_gap (closed loop)
  - name: actuator
    kind: fmu
    source: ../fmu/actuator_fmu.py          # pythonfmu script, built into the FMU cache on first use
    options: {project_files: [../fmu/fmu_vars.py]}
    parameters:
      unit: 1
      command_mode: 3                       # axis setpoints (slide m, tilt rad, stroke m)
      initial_slide: 0.15                   # m: under the film at the DEM's effector start
      initial_tilt: 0.0
      initial_stroke: 0.0
  - name: dem
    kind: fmu
    source: ../fmu/dem_fmu.py
    options: {project_files: [../fmu/dem_scenes.py, ../fmu/fmu_vars.py]}  # they key its build
    parameters:
      scene: psm
      n_effectors: 1
      effector1_x0: 0.15                    # m, as the actuator's initial slide
      parcel_x0: 1.3                        # m (4.4.2)
      parcel_mass: 0.7                      # kg (4.4.2)
      # the film: the scene's defaults (PsmParams: 0.8 m section, 50 mm spheres, edges 1.70 m, 2 % slack)
      particles_rate_hz: 0.0                # frames/s on zenoh for a live view (0 = off)
connections:
  - {from: wave.set_slide, to: actuator.set_slide}
  - {from: wave.set_tilt, to: actuator.set_tilt}
  - {from: wave.set_stroke, to: actuator.set_stroke}
  - {from: actuator.P_x, to: dem.effector1_x}
  - {from: actuator.P_y, to: dem.effector1_y}
  - {from: actuator.P_z, to: dem.effector1_z}
  - {from: actuator.v_x, to: dem.effector1_vx}
  - {from: actuator.v_y, to: dem.effector1_vy}
  - {from: actuator.v_z, to: dem.effector1_vz}
  - {from: actuator.phi_tilt, to: dem.effector1_tilt}
  - {from: actuator.omega_tilt, to: dem.effector1_omega}
  - {from: dem.parcel_x, to: wave.parcel_x}
recording:
  variables: [dem.parcel_x, dem.parcel_y, dem.parcel_z, dem.parcel_vx, actuator.P_x, actuator.P_z, wave.set_slide]
  every: 5             # every 0.1 s
  format: csv
