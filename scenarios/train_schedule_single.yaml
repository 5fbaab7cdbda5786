# The iterative learning schedule (reference 4.3.2, Fig. 4.11) from its defaults on the single-actuation
# task: n = d = 9 neurons per layer, m_a = 2 actor layers, m_c = 1 critic layer; n += 2 up to 128 on
# failure, then a new layer of 9; simplified stage until 95 % greedy success or 5000 episodes, then 150
# episodes on PSMSingleActuationComplex-v0 (same spaces, harder); a failure there grows the network and
# loops back. schedule.csv logs every stage and growth step. Stages train PPO (schedule.algo: a2c
# runs the same schedule with A2C-ER).
name: schedule_single
algo: schedule
env: PSMSingleActuationSimple-v0
seed: 5
explore_episodes: 300
explore_env_kwargs: {violation_ends_episode: false}
schedule:
  algo: ppo
  complex_env: PSMSingleActuationComplex-v0
  complex_target_success: 0.5
  # The reference's 5000 episodes per attempt (the default) took ~8 minutes for [9, 9] here, most of
  # them a few steps long; 1500 keeps the session's budget while covering what the 64-64 network
  # needed (600 episodes).
  simple_max_episodes: 1500
ppo:
  preset: small_master
  total_steps: 5000000
  overrides: {relative_pairs: [[6, 0], [7, 1], [8, 2]]}
eval:
  episodes: 30
  every: 150
  target_success: 0.95
  final_episodes: 100
policy_dir: agents/pretrained/schedule_single
