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
  total_steps: 500000
eval:
  episodes: 30
  every: 300
  target_success: 0.97
  final_episodes: 100
policy_dir: agents/pretrained/master_simple
# The reference's exploration phase (4.5.2): a collision costs -10 per step but does not end the episode.
# Here it lasts the whole training (the reference: the first 1000 of 10,000 episodes); with collisions
# ending episodes early on, PPO settled on colliding at once (-10 beats -2 per step of a long failure).
# The evaluations run on the environment as specified (a collision ends the episode and fails it).
explore_episodes: 1000000
explore_env_kwargs: {collision_ends_episode: false}
