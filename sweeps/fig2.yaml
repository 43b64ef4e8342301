description: >-
  The paper's Fig. 2 on the training scenario: MAGRL and its three ablations, 3 seeds each, with
  one recipe (choice_rl: the choice actor trained by MAGRL from scratch, no demonstration) and a
  fixed budget of 400 episodes per run (3-7 minutes of one core each). The Fig. 2 re-run of
  docs/results.md: uav-wet sweep sweeps/fig2.yaml --out runs/fig2, then
  uav-wet plot curves --sweep runs/fig2 --out docs/figures/fig2 --window 3 and
  uav-wet report --sweep runs/fig2.
params: params/paper_train.yaml
methods: [magrl, magrl-hoe, magrl-g, magrl-hoe-g]
seeds: 0-2
recipe: choice_rl
set:
  episodes: 400
