# Master agent (reference 4.5.1-4.5.2): PPO over the options {sub-agent 1, sub-agent 2, sub-control 1,
# sub-control 2} on the simplified two-unit environment, with the frozen pretrained sub-agents.
# Train the sub-agents first (train_sub_agent_1.yaml, train_sub_agent_2.yaml): bottom-up (4.3.4).
name: master_simple
algo: ppo
env: PSMMasterSimple-v0
env_kwargs: {}            # sub_agents: null loads agents/pretrained/sub_agent_{1,2}
seed: 3
ppo:
  preset: small_master    # 64-64 networks, gamma 0.99; reference_master is the reference's 512-1024-1024
  total_steps: 700000
  ent_coef_after: [390000, 0.0]   # sharpen the policy for the greedy evaluation (fine-tuning)
eval:
  episodes: 30
  every: 300
  target_success: 0.97
  final_episodes: 100
policy_dir: agents/pretrained/master_simple
# The reference's exploration phase (4.5.2): for the first 1000 episodes a collision costs -10 per step
# but does not end the episode; afterwards it ends (and fails) it, as in the evaluations.
explore_episodes: 1000
explore_env_kwargs: {collision_ends_episode: false}
