name: sub_agent_1
algo: ppo
env: PSMSubTask1-v0
env_kwargs: {}
episodes: 5000
seed: 1
stop_at_success: true
output_dir: null
policy_dir: agents/pretrained/sub_agent_1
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
  preset: small_sub_agent
  total_steps: 400000
  overrides: {}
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
eval:
  episodes: 30
  every: 200
  target_success: 0.97
  final_episodes: 100
  seed: 10000
