description: >-
  The device-choice actor (uav_wet.act.choice_actor: each UAV picks a device or loiter and WET,
  then flies straight there), first taught by DAgger from the route planner, then trained by
  MAGRL (discrete SAC with the global critic) on a mix of its own and the planner's
  experience (RLPD: half of every batch from planner episodes, LayerNorm critics), with a
  behaviour-cloning term on the planner's part; the critics learn alone for the first
  actor_warmup updates. Training reward: progress shaping and
  xi2 = 1e-6 as mlp_shaped. Every item is a documented deviation from the paper.
actor: choice
choice_decode: matching
critic_norm: true
demo_episodes: 200
bc_weight: 1.0
actor_warmup: 2000
dagger_iterations: 12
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
episodes: 2400
learning_starts: 256
eval_every: 5
eval_episodes: 50
max_minutes: 55
