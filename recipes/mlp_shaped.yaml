description: >-
  The paper's mlp actor with relative device positions in its input (obs_mode device_xy, the
  default), a Cartesian velocity map,
  progress shaping of the training reward (k 5, g 1, c 1), xi2 = 1e-6 in the training reward,
  gamma 0.9, tau 0.995, learning rates 1e-3, 3 x 128 local networks. Each item is a documented
  deviation; it learns paper_test, not paper_train or hard.
speed_map: cartesian
width: 128
depth: 3
shaping_k: 5.0
shaping_gamma: 1.0
shaping_charge: 1.0
train_xi2: 1.0e-6
tau: 0.995
gamma: 0.9
lr: 1.0e-3
actor_lr: 1.0e-3
episodes: 2400
