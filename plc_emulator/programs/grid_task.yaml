# The reference's IPC-RL example (4.6.1) as a soft-PLC: the grid task behind the RL handshake block.
# Serve it:  cosim plc serve plc_emulator/programs/grid_task.yaml --s7 127.0.0.1:1102
name: grid_task
description: 400 x 200 x 100 grid, six discrete actions, handshake in DB100 (see programs/handshake.py)
program: plc_emulator.programs.grid_task:GridTaskProgram
cycle_time_s: 0.001        # OB1 period (s); one action is executed per request, in one scan
watchdog_s: 0.1            # s
clock: virtual             # lock-step: the agent advances the PLC (rl.advance or sys.advance)
system_db: 1
parameters:
  size: [400, 200, 100]    # grid elements (L x W x H)
  target: [300, 150, 50]   # target element; null draws one per episode
  margin: 2                # +-elements that count as reached
  boundary_reward: -200.0
  target_reward: 1000.0
  max_steps: 1000
  delay_probability: 0.05  # executed action = previous one with this chance (communication delay)
  state_offset: [8.0, -8.0, 6.0]  # elements added to the reported state (its deviation from the true position)
  seed: 0                  # noise and start positions; a reset with rl.seed != 0 reseeds
  move_time_s: 0.0         # PLC time before a step's result is reported (s); 0: in the same scan
  handshake_db: 100
tags:
  # agent -> PLC: one S7 write of DB100 bytes 0..43
  - {name: rl.action_seq, address: DB100.DBD0:DINT, access: readwrite, description: bumped by the agent after writing an action}
  - {name: rl.advance, address: DB100.DBD4:DINT, access: readwrite, trigger: advance, description: lock-step scans to run after this write}
  - {name: rl.command, address: DB100.DBD8:DINT, access: readwrite, description: "1 step, 2 reset"}
  - {name: rl.seed, address: DB100.DBD12:DINT, access: readwrite, description: reseed at reset (0 keeps the stream)}
  - {name: rl.action, address: DB100.DBD16:DINT, access: readwrite, description: "0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z"}
  - {name: rl.action_vec, address: "DB100.DBD20:REAL[6]", access: readwrite, description: unused by the grid task}
  # PLC -> agent: one S7 read of DB100 bytes 44..127
  - {name: rl.state_seq, address: DB100.DBD44:DINT, access: read, description: equals action_seq once the action is done}
  - {name: rl.reward, address: DB100.DBD48:REAL, access: read}
  - {name: rl.done, address: DB100.DBX52.0:BOOL, access: read}
  - {name: rl.safe, address: DB100.DBX52.1:BOOL, access: read, description: end-of-episode safe state (policy updates allowed)}
  - {name: rl.truncated, address: DB100.DBX52.2:BOOL, access: read}
  - {name: rl.state_len, address: DB100.DBW54:INT, access: read}
  - {name: rl.episode, address: DB100.DBD56:DINT, access: read}
  - {name: rl.step, address: DB100.DBD60:DINT, access: read}
  - {name: rl.state, address: "DB100.DBD64:REAL[16]", access: read, unit: element, description: "grid position x, y, z"}
