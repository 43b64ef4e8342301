description: >-
  Seconds per run, for tests and first tries: the choice recipe's path (one DAgger round,
  demonstrations, RL with the global critic) with tiny networks and a handful of episodes.
  Learns next to nothing.
actor: choice
choice_hidden: 16
width: 16
depth: 2
att_dim: 8
global_hidden: 16
critic_norm: true
demo_episodes: 2
bc_weight: 0.5
dagger_iterations: 1
dagger_envs: 2
dagger_updates: 5
dagger_batch: 32
episodes: 4
n_envs: 2
batch_size: 32
learning_starts: 40
updates_per_step: 0.5
eval_episodes: 2
eval_every: 1
tensorboard: false
