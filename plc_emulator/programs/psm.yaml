# The PSM's soft-PLC (4.1.2): axis control of two actuator-units, E-stop, camera inputs, RL handshake.
# Serve it:  cosim plc serve plc_emulator/programs/psm.yaml --s7 127.0.0.1:1102 --opcua opc.tcp://127.0.0.1:4840
# Limits: Table 4.1 (accelerations, velocities); travel: fmu/actuator.py's Geometry (3.5 m, +-20 deg, 0.55 m).
name: psm
description: Peristaltic Sortation Machine, one table with two actuator-units
program: plc_emulator.programs.psm:PsmProgram
cycle_time_s: 0.001        # OB1 period (s)
watchdog_s: 0.1            # a scan longer than this puts the CPU in STOP (s)
clock: virtual             # virtual: lock-step driven by a master; realtime: wall clock (HIL)
system_db: 1
parameters:
  n_units: 2
  rl_step_s: 0.5           # PLC time an RL action is executed before state is reported (s)
  parcel_goal_x_m: 3.0     # episode done when the parcel passes this x (m)
  max_steps: 200           # RL steps per episode
  handshake_db: 100
  limits:                  # Table 4.1 and software limit switches, SI units
    slide: {a_max: 1.0, v_max: 1.0, lo: 0.0, hi: 3.5}            # m/s^2, m/s, m, m
    tilt: {a_max: 0.9, v_max: 0.36, lo: -0.349066, hi: 0.349066}  # rad/s^2, rad/s, rad, rad
    lift: {a_max: 0.5, v_max: 0.36, lo: 0.0, hi: 0.55}            # m/s^2, m/s, m, m
areas:
  - {area: M, size: 256}   # marker memory for HMI scratch data (untagged bytes are writable)
tags:
  # HMI recipe: 16 retentive REALs (kept across a warm restart), also the benchmark's 64-byte block
  - {name: hmi.recipe, address: "DB20.DBD0:REAL[16]", access: readwrite, retain: true, description: HMI recipe values}
  # inputs (written by the plant or the co-simulation; latched at the start of each scan)
  - {name: estop_ok, address: "%I0.0", access: readwrite, initial: true, description: "E-stop channel, normally closed (0 = E-stop)"}
  - {name: parcel_valid, address: "%I0.1", access: readwrite, description: the camera sees a parcel}
  - {name: parcel_x, address: "%ID4:REAL", access: readwrite, unit: m, description: camera parcel position x}
  - {name: parcel_y, address: "%ID8:REAL", access: readwrite, unit: m, description: camera parcel position y}
  # unit 1: instance block DB10, drive setpoints QD0..QD8
  - {name: unit1.slide_sp, address: DB10.DBD0:REAL, access: readwrite, unit: m, initial: 0.5, description: manual setpoint}
  - {name: unit1.tilt_sp, address: DB10.DBD4:REAL, access: readwrite, unit: rad, initial: 0.0, description: manual setpoint}
  - {name: unit1.lift_sp, address: DB10.DBD8:REAL, access: readwrite, unit: m, initial: 0.1, description: manual setpoint}
  - {name: unit1.enable, address: DB10.DBX12.0:BOOL, access: readwrite, initial: true}
  - {name: unit1.auto, address: DB10.DBX12.1:BOOL, access: readwrite, description: setpoints from the RL handshake}
  - {name: unit1.reset, address: DB10.DBX12.2:BOOL, access: readwrite, description: rising edge acknowledges faults}
  - {name: unit1.slide_pos, address: DB10.DBD16:REAL, access: read, unit: m, description: commanded profile position}
  - {name: unit1.tilt_pos, address: DB10.DBD20:REAL, access: read, unit: rad, description: commanded profile position}
  - {name: unit1.lift_pos, address: DB10.DBD24:REAL, access: read, unit: m, description: commanded profile position}
  - {name: unit1.slide_vel, address: DB10.DBD28:REAL, access: read, unit: m/s}
  - {name: unit1.tilt_vel, address: DB10.DBD32:REAL, access: read, unit: rad/s}
  - {name: unit1.lift_vel, address: DB10.DBD36:REAL, access: read, unit: m/s}
  - {name: unit1.status, address: DB10.DBW40:WORD, access: read, description: "bits: 0 enabled, 1 auto, 2 moving, 3 in position, 4 E-stop, 5 fault"}
  - {name: unit1.fault, address: DB10.DBW42:WORD, access: read, description: "bits: 0 E-stop, 1 slide, 2 tilt, 3 lift soft limit"}
  - {name: unit1.slide_cmd, address: QD0:REAL, access: read, unit: m, initial: 0.5, retain: true, description: drive position setpoint}
  - {name: unit1.tilt_cmd, address: QD4:REAL, access: read, unit: rad, initial: 0.0, retain: true, description: drive position setpoint}
  - {name: unit1.lift_cmd, address: QD8:REAL, access: read, unit: m, initial: 0.1, retain: true, description: drive position setpoint}
  - {name: unit1.drives_on, address: Q24.0:BOOL, access: read, description: drives powered}
  # unit 2: instance block DB11, drive setpoints QD12..QD20
  - {name: unit2.slide_sp, address: DB11.DBD0:REAL, access: readwrite, unit: m, initial: 2.5, description: manual setpoint}
  - {name: unit2.tilt_sp, address: DB11.DBD4:REAL, access: readwrite, unit: rad, initial: 0.0, description: manual setpoint}
  - {name: unit2.lift_sp, address: DB11.DBD8:REAL, access: readwrite, unit: m, initial: 0.1, description: manual setpoint}
  - {name: unit2.enable, address: DB11.DBX12.0:BOOL, access: readwrite, initial: true}
  - {name: unit2.auto, address: DB11.DBX12.1:BOOL, access: readwrite, description: setpoints from the RL handshake}
  - {name: unit2.reset, address: DB11.DBX12.2:BOOL, access: readwrite, description: rising edge acknowledges faults}
  - {name: unit2.slide_pos, address: DB11.DBD16:REAL, access: read, unit: m, description: commanded profile position}
  - {name: unit2.tilt_pos, address: DB11.DBD20:REAL, access: read, unit: rad, description: commanded profile position}
  - {name: unit2.lift_pos, address: DB11.DBD24:REAL, access: read, unit: m, description: commanded profile position}
  - {name: unit2.slide_vel, address: DB11.DBD28:REAL, access: read, unit: m/s}
  - {name: unit2.tilt_vel, address: DB11.DBD32:REAL, access: read, unit: rad/s}
  - {name: unit2.lift_vel, address: DB11.DBD36:REAL, access: read, unit: m/s}
  - {name: unit2.status, address: DB11.DBW40:WORD, access: read, description: "bits: 0 enabled, 1 auto, 2 moving, 3 in position, 4 E-stop, 5 fault"}
  - {name: unit2.fault, address: DB11.DBW42:WORD, access: read, description: "bits: 0 E-stop, 1 slide, 2 tilt, 3 lift soft limit"}
  - {name: unit2.slide_cmd, address: QD12:REAL, access: read, unit: m, initial: 2.5, retain: true, description: drive position setpoint}
  - {name: unit2.tilt_cmd, address: QD16:REAL, access: read, unit: rad, initial: 0.0, retain: true, description: drive position setpoint}
  - {name: unit2.lift_cmd, address: QD20:REAL, access: read, unit: m, initial: 0.1, retain: true, description: drive position setpoint}
  - {name: unit2.drives_on, address: Q24.1:BOOL, access: read, description: drives powered}
  # RL handshake block (programs/handshake.py): agent -> PLC bytes 0..43, PLC -> agent bytes 44..127
  - {name: rl.action_seq, address: DB100.DBD0:DINT, access: readwrite}
  - {name: rl.advance, address: DB100.DBD4:DINT, access: readwrite, trigger: advance}
  - {name: rl.command, address: DB100.DBD8:DINT, access: readwrite}
  - {name: rl.seed, address: DB100.DBD12:DINT, access: readwrite}
  - {name: rl.action, address: DB100.DBD16:DINT, access: readwrite}
  - {name: rl.action_vec, address: "DB100.DBD20:REAL[6]", access: readwrite}
  - {name: rl.state_seq, address: DB100.DBD44:DINT, access: read}
  - {name: rl.reward, address: DB100.DBD48:REAL, access: read}
  - {name: rl.done, address: DB100.DBX52.0:BOOL, access: read}
  - {name: rl.safe, address: DB100.DBX52.1:BOOL, access: read}
  - {name: rl.truncated, address: DB100.DBX52.2:BOOL, access: read}
  - {name: rl.state_len, address: DB100.DBW54:INT, access: read}
  - {name: rl.episode, address: DB100.DBD56:DINT, access: read}
  - {name: rl.step, address: DB100.DBD60:DINT, access: read}
  - {name: rl.state, address: "DB100.DBD64:REAL[16]", access: read}
