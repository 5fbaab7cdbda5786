# Sub-agent 2 (reference 4.5.1-4.5.2): PPO brings unit 2 into the buffer zone in front of a random parcel.
# `cosim train scenarios/train_sub_agent_2.yaml`; the reference network is preset reference_sub_agent.
name: sub_agent_2
algo: ppo
env: PSMSubTask2-v0
seed: 2
ppo:
  preset: small_sub_agent   # 64-64 actor and critic, gamma 0.9 (the reference's), unit-to-target features
  total_steps: 400000
eval:
  episodes: 30
  every: 200
  target_success: 0.97
  final_episodes: 100
policy_dir: agents/pretrained/sub_agent_2
