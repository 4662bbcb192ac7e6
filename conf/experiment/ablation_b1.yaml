# @package _global_
# Ablation `b1`: the hysteresis parameter B1 of (4), on case3.
# One Hydra multirun; `make ablation-b1` runs it and writes reports/ablations/b1.md:
#   it2exp-run -m experiment=ablation_b1      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/b1/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_b1
hydra:
  sweep:
    dir: experiments/ablations/b1
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      hysteresis.b1: '0.0,0.345,0.5,1.0,1.5'
