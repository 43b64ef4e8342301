description: >-
  The device-choice actor trained by MAGRL alone (discrete SAC with the global critic), with no
  demonstration of any kind: no DAgger, no planner episodes in the batch, no cloning term. What
  stays of the choice recipe: the actor and its options, LayerNorm critics, the training reward
  (progress shaping, xi2 = 1e-6), gamma 0.95, tau 0.995 and the learning rates; uniform random
  options for the first learning_starts transitions. Used for the paper's Fig. 2 comparison
  of the four methods, which the paper trains from scratch.
actor: choice
choice_decode: matching
critic_norm: true
gamma: 0.95
tau: 0.995
lr: 3.0e-4
actor_lr: 3.0e-5
alpha_lr: 3.0e-4
init_alpha: 0.01
shaping_k: 5.0
shaping_gamma: 1.0
shaping_charge: 1.0
train_xi2: 1.0e-6
att_dim: 32
global_hidden: 128
episodes: 800
eval_every: 5
eval_episodes: 50
max_minutes: 55
