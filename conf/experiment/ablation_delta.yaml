# @package _global_
# Ablation `delta`: the footprint half-width delta of the uncertain means (0 = the type-1 limit), on case3.
# One Hydra multirun; `make ablation-delta` runs it and writes reports/ablations/delta.md:
#   it2exp-run -m experiment=ablation_delta      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/delta/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_delta
hydra:
  sweep:
    dir: experiments/ablations/delta
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'it2'
      controller: 'iait2f,baseline'
      approximator.delta: '0.0,0.1,0.25,0.5,0.75,1.0'
