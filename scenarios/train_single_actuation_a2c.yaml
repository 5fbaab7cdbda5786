# Single-actuation transport with the reference's algorithm (4.4.3): A2C with experience replay
# (FIFO of 100, batches of 50 after every step, gamma 0.99, Adam, he_uniform, ReLU, softmax actor).
# Learning rate and entropy bonus are raised from the reference's 5e-5 / 0 to learn within minutes.
name: single_actuation_a2c
algo: a2c
env: PSMSingleActuationSimple-v0
seed: 6
episodes: 5000
a2c: {actor_hidden: [32, 32], critic_hidden: [32, 32], lr_actor: 0.0003, lr_critic: 0.0003, entropy_coef: 0.01}
eval: {episodes: 30, every: 200, target_success: 0.95, final_episodes: 100}
