description: >-
  Seconds per trial, for tests and first tries: two methods x two seeds of the smoke recipe on
  the test scenario.
params: params/paper_test.yaml
methods: [magrl, magrl-g]
seeds: 0-1
recipe: smoke
