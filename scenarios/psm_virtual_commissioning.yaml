# Virtual commissioning of the PSM's PLC program (reference 4.1.2, 4.6) against the twin:
# the soft-PLC runs plc_emulator/programs/psm.py and is reached over S7 (TCP on loopback, the
# emulator started by the participant); a scripted HMI writes the units' manual setpoints,
# the PLC's axis profiles drive both actuator FMUs through their drive setpoints (QD0..QD20),
# and the DEM FMU's parcel position is the PLC's camera input tag (%ID4, %ID8).
#
#   hmi (python) --u1_*, u2_* setpoints--> plc (S7: unit<u>.*_sp)
#   plc --unit<u>.*_cmd--> actuator1, actuator2 (FMUs, axis setpoints) --P, v, tilt--> dem (FMU)
#   dem --parcel_x, parcel_y--> plc (camera tags parcel_x, parcel_y)
#
# The actuator FMUs run in command mode 4 (cyclic synchronous position: they follow the PLC's
# profile step by step, as servo drives behind a PLC's interpolator do). The PLC's units start
# where its drive setpoints are initialised (0.5 m and 2.5 m, lift 0.1 m); so do the actuators
# and the DEM's effectors.
name: psm_virtual_commissioning
description: The PSM PLC program drives both actuator FMUs over S7; the DEM parcel is its camera input
start_time: 0.0      # s
stop_time: 13.0      # s
step_size: 0.02      # s: 20 PLC scans of 1 ms per step (virtual clock, lock-step)
algorithm: jacobi
participants:
  - name: hmi
    kind: python
    source: psm_wave.py:handover
    options:
      inputs: {}
      outputs: {u1_slide: 0.5, u1_tilt: 0.0, u1_stroke: 0.1, u2_slide: 2.5, u2_tilt: 0.0, u2_stroke: 0.1}
      parameters:             # the scene's wave (full stroke, 0.5 m/s), then the hand-over
        x1_start: 1.0         # m, unit 1 lifts here, behind the parcel
        x2_start: 2.5         # m, unit 2 waits here, low under the film
        handover_x: 2.0       # m, unit 1 carries the parcel this far, then lowers and parks
        x1_park: 0.6          # m
        x_end: 3.3            # m, unit 2 carries it on to here
        stroke_up: 0.55       # m, wave height (full stroke)
        t_lift: 2.0           # s, time to lift 0.55 m (Table 4.1 trapezoid)
        v_wave: 0.5           # m/s
        t_lower: 2.0          # s, time to lower before the units move
        t_swap: 3.5           # s, from unit 1's stop to unit 2's lift
  - name: plc
    kind: plc
    source: ../plc_emulator/programs/psm.yaml
    start_values: {parcel_valid: true}
    options:
      protocol: s7
      emulator: true          # start the soft-PLC of `source` in this process, S7 on 127.0.0.1:<free port>
      clock: virtual
      inputs:
        u1_slide_sp: unit1.slide_sp
        u1_tilt_sp: unit1.tilt_sp
        u1_lift_sp: unit1.lift_sp
        u2_slide_sp: unit2.slide_sp
        u2_tilt_sp: unit2.tilt_sp
        u2_lift_sp: unit2.lift_sp
        parcel_x: parcel_x
        parcel_y: parcel_y
        parcel_valid: parcel_valid
      outputs:
        u1_slide_cmd: unit1.slide_cmd
        u1_tilt_cmd: unit1.tilt_cmd
        u1_lift_cmd: unit1.lift_cmd
        u2_slide_cmd: unit2.slide_cmd
        u2_tilt_cmd: unit2.tilt_cmd
        u2_lift_cmd: unit2.lift_cmd
        u1_status: unit1.status
        u2_status: unit2.status
  - name: actuator1
    kind: fmu
    source: ../fmu/actuator_fmu.py
    options: {project_files: [../fmu/fmu_vars.py]}
    parameters: {unit: 1, command_mode: 4, initial_slide: 0.5, initial_tilt: 0.0, initial_stroke: 0.1}
  - name: actuator2
    kind: fmu
    source: ../fmu/actuator_fmu.py
    options: {project_files: [../fmu/fmu_vars.py]}
    parameters: {unit: 2, command_mode: 4, initial_slide: 2.5, initial_tilt: 0.0, initial_stroke: 0.1}
  - name: dem
    kind: fmu
    source: ../fmu/dem_fmu.py
    options: {project_files: [../fmu/dem_scenes.py, ../fmu/fmu_vars.py]}  # they key its build
    parameters: {scene: psm, n_effectors: 2, effector1_x0: 0.5, effector2_x0: 2.5, parcel_x0: 1.3,
                 parcel_mass: 0.7}
connections:
  - {from: hmi.u1_slide, to: plc.u1_slide_sp}
  - {from: hmi.u1_tilt, to: plc.u1_tilt_sp}
  - {from: hmi.u1_stroke, to: plc.u1_lift_sp}
  - {from: hmi.u2_slide, to: plc.u2_slide_sp}
  - {from: hmi.u2_tilt, to: plc.u2_tilt_sp}
  - {from: hmi.u2_stroke, to: plc.u2_lift_sp}
  - {from: plc.u1_slide_cmd, to: actuator1.set_slide}
  - {from: plc.u1_tilt_cmd, to: actuator1.set_tilt}
  - {from: plc.u1_lift_cmd, to: actuator1.set_stroke}
  - {from: plc.u2_slide_cmd, to: actuator2.set_slide}
  - {from: plc.u2_tilt_cmd, to: actuator2.set_tilt}
  - {from: plc.u2_lift_cmd, to: actuator2.set_stroke}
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
  - {from: dem.parcel_x, to: plc.parcel_x}
  - {from: dem.parcel_y, to: plc.parcel_y}
recording:
  variables: [dem.parcel_x, dem.parcel_z, plc.u1_slide_cmd, plc.u1_lift_cmd, actuator1.P_x, actuator1.P_z,
              plc.u2_slide_cmd, actuator2.P_x, plc.u1_status]
  every: 5
  format: csv
