description: >-
  The device-choice actor (uav_wet.marl.choice: each UAV picks a device or loiter and WET,
  then flies straight there), first taught by DAgger from the route planner, then trained by
  MAGRL (discrete SAC with the global critic) on a mix of its own and the planner's
  experience (RLPD: half of every batch from planner episodes, LayerNorm critics), with a
  behaviour-cloning term on the planner's part; the critics learn alone for the first
  actor_warmup updates. Training reward: progress shaping and
  xi2 = 1e-6 as mlp_shaped. Every item is a documented deviation from the paper.
actor: choice
choice_hidden: 64
choice_decode: matching
critic_hidden: 32
critic_norm: true
demo_episodes: 200
demo_ratio: 0.5
bc_weight: 1.0
actor_warmup: 2000
dagger_iterations: 12
dagger_envs: 16
dagger_updates: 300
dagger_batch: 256
dagger_lr: 1.0e-3
gamma: 0.95
tau: 0.995
lr: 3.0e-4
actor_lr: 3.0e-5
alpha_lr: 3.0e-4
init_alpha: 0.01
choice_entropy: 0.05
shaping_k: 5.0
shaping_gamma: 1.0
shaping_charge: 1.0
train_xi2: 1.0e-6
att_dim: 32
global_hidden: 128
batch_size: 128
n_envs: 8
episodes: 2400
updates_per_step: 1.0
learning_starts: 256
eval_every: 5
eval_episodes: 50
max_minutes: 55
