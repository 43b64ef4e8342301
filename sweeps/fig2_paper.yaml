description: >-
  Fig. 2 with the paper's own recipe (the mlp actor Actor_L, unshaped reward): the four methods,
  3 seeds, 15 minutes of one core each. Measured for one seed of MAGRL: it learns nothing within
  that budget (docs/results.md, Fig. 2 re-run).
params: params/paper_train.yaml
methods: [magrl, magrl-hoe, magrl-g, magrl-hoe-g]
seeds: 0-2
recipe: paper
set:
  max_minutes: 15
