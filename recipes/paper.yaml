description: >-
  MAGRL as the paper describes it (Sec. IV-V, Table II): the paper's Actor_L (an MLP from the
  local state s_u alone to [V, phi, C]), 4 x 256 local networks, gamma 0.985, epsilon 0.8,
  tau 0.999, learning rates 2e-4 (actor 3e-4), replay 2^17, batch 128, the paper's reward
  unshaped. The one setting that is not the paper's is the SAC target entropy, -dim(A) = -3
  (MODEL.md: the printed |s_u| makes alpha diverge). What the paper leaves open (episodes,
  environments, warm-up, update ratio) is this project's choice.
actor: mlp
obs_mode: paper
speed_map: affine
heading_scale: 1.0
width: 256
depth: 4
att_dim: 64
global_hidden: 256
gamma: 0.985
epsilon: 0.8
tau: 0.999
lr: 2.0e-4
actor_lr: 3.0e-4
alpha_lr: 2.0e-4
init_alpha: 0.05
target_entropy: -3.0
batch_size: 128
buffer_size: 131072
shaping_k: 0.0
episodes: 2000
n_envs: 8
updates_per_step: 1.0
learning_starts: 2000
