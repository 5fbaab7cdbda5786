# Single-actuation transport on the simplified environment (reference 4.4.2-4.4.3).
# `cosim train scenarios/train_single_actuation_simple.yaml` writes agents/pretrained/single_actuation_simple.
# PPO (stable-baselines3) with 64-64 networks that also see the parcel-to-effector difference; the
# reference's A2C with experience replay is `algo: a2c` (see train_single_actuation_a2c.yaml).
name: single_actuation_simple
algo: ppo
env: PSMSingleActuationSimple-v0
seed: 4
# exploration phase: a violation costs -10 but does not end the episode (cf. the reference's master, 4.5.2)
explore_episodes: 300
explore_env_kwargs: {violation_ends_episode: false}
ppo:
  preset: small_master      # 64-64, gamma 0.99, entropy 0.01, 4 envs x 256 steps per update
  total_steps: 600000
  overrides: {relative_pairs: [[6, 0], [7, 1], [8, 2]]}
eval:
  episodes: 30
  every: 300
  target_success: 0.97
  final_episodes: 100
policy_dir: agents/pretrained/single_actuation_simple
