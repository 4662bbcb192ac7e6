# @package _global_
# Ablation `c`: the hysteresis slope c of (4) (c > B1 gives a real backlash, errata 7), on case3.
# One Hydra multirun; `make ablation-c` runs it and writes reports/ablations/c.md:
#   it2exp-run -m experiment=ablation_c      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/c/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_c
hydra:
  sweep:
    dir: experiments/ablations/c
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      hysteresis.c: '0.5,1.0,1.5,2.0,3.0'
