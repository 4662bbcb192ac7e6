# @package _global_
# Ablation `alpha`: the hysteresis rate alpha of (4), on case3.
# One Hydra multirun; `make ablation-alpha` runs it and writes reports/ablations/alpha.md:
#   it2exp-run -m experiment=ablation_alpha      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/alpha/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_alpha
hydra:
  sweep:
    dir: experiments/ablations/alpha
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      hysteresis.alpha: '0.1,0.3,1.0,3.0'
