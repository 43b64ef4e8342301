description: >-
  The paper's Fig. 2 decided: MAGRL and its three ablations on the training scenario with 10 seeds
  each (40 trials), the recipe and budget of sweeps/fig2.yaml (choice_rl, 400 episodes per run,
  4-14 minutes of one core each; about 3 hours on 2 cores; a stopped sweep resumes). uav-wet sweep
  sweeps/fig2_10.yaml --out runs/fig2_10, then uav-wet report --sweep runs/fig2_10: per method the
  95 % intervals over its seeds, and each ablation against MAGRL (difference with its Welch
  interval, Hedges' g, and the smallest difference the 10 seeds could have detected).
params: params/paper_train.yaml
methods: [magrl, magrl-hoe, magrl-g, magrl-hoe-g]
seeds: 0-9
recipe: choice_rl
set:
  episodes: 400
