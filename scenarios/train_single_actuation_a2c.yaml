# Single-actuation transport with the reference's algorithm (4.4.3): A2C with experience replay
# (FIFO of 100, batches of 50 after every step, gamma 0.99, Adam, he_uniform, ReLU, softmax actor).
# Changed from the reference to learn within a minute: 64-64 networks (the reference's schedule ended
# on 30/35), learning rates 1e-4 (actor) and 3e-4 (critic) instead of 5e-5, an entropy bonus of 0.02.
name: single_actuation_a2c
algo: a2c
env: PSMSingleActuationSimple-v0
seed: 8
episodes: 5000
a2c: {actor_hidden: [64, 64], critic_hidden: [64, 64], lr_actor: 0.0001, lr_critic: 0.0003, entropy_coef: 0.02}
eval: {episodes: 30, every: 200, target_success: 0.95, final_episodes: 100}
policy_dir: agents/pretrained/single_actuation_a2c
