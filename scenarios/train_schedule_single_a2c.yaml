# The iterative learning schedule (reference 4.3.2) from all its defaults (n = d = 9, m_a = 2, m_c = 1,
# n += 2 up to 128, 5000 simplified episodes per attempt, 150 complex episodes) with the reference's
# learner, A2C with experience replay (hyperparameters as in train_single_actuation_a2c.yaml).
name: schedule_single_a2c
algo: schedule
env: PSMSingleActuationSimple-v0
seed: 9
schedule:
  algo: a2c
  complex_env: PSMSingleActuationComplex-v0
  complex_target_success: 0.5
a2c: {lr_actor: 0.0001, lr_critic: 0.0003, entropy_coef: 0.02}
eval: {episodes: 30, every: 200, target_success: 0.95, final_episodes: 100}
policy_dir: agents/pretrained/schedule_single_a2c
