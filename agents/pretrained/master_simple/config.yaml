name: master_simple
algo: ppo
env: PSMMasterSimple-v0
env_kwargs: {}
episodes: 5000
seed: 3
explore_episodes: 1000
explore_env_kwargs:
  collision_ends_episode: false
stop_at_success: true
output_dir: null
policy_dir: agents/pretrained/master_simple
checkpoint_every: 200
torch_threads: 1
a2c:
  actor_hidden: null
  critic_hidden: null
  buffer_size: null
  batch_size: null
  gamma: null
  lr_actor: null
  lr_critic: null
  entropy_coef: null
ppo:
  preset: small_master
  total_steps: 700000
  overrides: {}
  ent_coef_after:
  - 390000
  - 0.0
acrl:
  k: 2
  episodes_per_env: 150
  step_delay_s: 0.0
schedule:
  complex_env: PSMSingleActuationComplex-v0
  width: null
  actor_layers: 2
  width_step: 2
  width_max: 128
  simple_max_episodes: 5000
  complex_episodes: 150
  max_attempts: 20
  algo: a2c
  complex_target_success: 0.5
eval:
  episodes: 30
  every: 300
  target_success: 0.97
  final_episodes: 100
  seed: 10000
