description: >-
  The levers on the hard scenario, one at a time (docs/results.md, "The levers, one at a time"; docs/experiments.md): MAGRL
  with the choice recipe and variants of it, 3 seeds, a fixed budget of 12 minutes of training
  on one core per run. uav-wet report --sweep runs/hard gives the table.
params: params/hard.yaml
methods: [magrl]
seeds: 0-2
recipe: choice
set:
  max_minutes: 12
variants:
  full: {}
  no_dagger: {dagger_iterations: 0, actor_warmup: 0}
  dagger_only: {dagger_iterations: 60}
  pure_rl: {recipe: choice_rl}
  no_dagger_no_ln: {dagger_iterations: 0, actor_warmup: 0, critic_norm: false}
  no_dagger_no_bc: {dagger_iterations: 0, actor_warmup: 0, bc_weight: 0}
