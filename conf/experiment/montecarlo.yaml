# @package _global_
# Monte Carlo study (issue "Beyond the paper"): every source of randomness on, drawn per
# seed. Apply it on top of a case, which keeps the case's name (and so its cell):
#   it2exp-run 'experiment=[case3,montecarlo]' approximator=type1 controller=baseline
# `make montecarlo` runs the 12 cells (cases 1-3 x approximator x controller) into
# experiments/montecarlo/<case>/<approximator>-<controller>/ and writes reports/montecarlo/.
defaults:
  - override /disturbance: bandlimited
  - override /noise: small
  - override /uncertainty: param10
  - override /perturbation: small

seeds: 200
# two batches of 100 runs, one per worker process (n_jobs: 2)
batch_size: 100
