name: schedule_single_a2c
algo: schedule
env: PSMSingleActuationSimple-v0
env_kwargs: {}
episodes: 5000
seed: 9
explore_episodes: 0
explore_env_kwargs: {}
stop_at_success: true
output_dir: null
policy_dir: agents/pretrained/schedule_single_a2c
checkpoint_every: 200
torch_threads: 1
a2c:
  actor_hidden: null
  critic_hidden: null
  buffer_size: null
  batch_size: null
  gamma: null
  lr_actor: 0.0001
  lr_critic: 0.0003
  entropy_coef: 0.02
ppo:
  preset: small_sub_agent
  total_steps: 200000
  overrides: {}
  ent_coef_after: null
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
  every: 200
  target_success: 0.95
  final_episodes: 100
  seed: 10000
