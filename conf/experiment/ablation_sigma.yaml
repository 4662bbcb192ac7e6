# @package _global_
# Ablation `sigma`: the sigma convention: sigma = 2 as the standard deviation or as the variance (errata 8b), on case3.
# One Hydra multirun; `make ablation-sigma` runs it and writes reports/ablations/sigma.md:
#   it2exp-run -m experiment=ablation_sigma      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/sigma/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_sigma
hydra:
  sweep:
    dir: experiments/ablations/sigma
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      approximator.sigma_is: 'std,variance'
