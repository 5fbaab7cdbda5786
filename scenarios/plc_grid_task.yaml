# RL-PLC (4.6.1): pre-train PPO on the Python grid, baseline on the soft-PLC, re-train on the
# PLC (policy updates only between episodes, in the PLC's safe state), test on the PLC.
#   cosim train scenarios/plc_grid_task.yaml            (resumable: --resume)
# Outputs: results/train/plc_grid_task/ (stage PNGs, results.md table, agent.pt, stages.json).
kind: plc_grid
name: plc_grid_task
plc: plc_emulator/programs/grid_task.yaml   # the PLC's grid program: delay noise and a state offset
plc_parameters: {}                          # overrides of its parameters, e.g. {delay_probability: 0.1}
protocol: s7                                # s7 | opcua: how the agent reaches the handshake block DB100
seed: 0
ppo:                                        # 4.6.1: one hidden layer of 64 (ReLU), softmax, lr 2e-3, clip 0.2, 4 epochs
  hidden: 64
  learning_rate: 2.0e-3
  clip_range: 0.2
  n_epochs: 4
  ent_coef: 0.0
pretrain: {max_episodes: 9000, target_success: 0.98, window: 200}   # Python grid, <= 1000 steps an episode
baseline_episodes: 1000
retrain: {max_episodes: 10000, target_success: 0.99, window: 300}
test_episodes: 1000
greedy: false          # sample the softmax in baseline and test (a greedy grid policy can oscillate)
