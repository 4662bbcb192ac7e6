# @package _global_
# Ablation `spread`: the spread of the 7 antecedent centres (linspace(-s, s, 7); the paper gives none, errata 8a), on case3.
# One Hydra multirun; `make ablation-spread` runs it and writes reports/ablations/spread.md:
#   it2exp-run -m experiment=ablation_spread      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/spread/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_spread
hydra:
  sweep:
    dir: experiments/ablations/spread
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      approximator.centres: '[-0.75,-0.5,-0.25,0,0.25,0.5,0.75],[-1.5,-1,-0.5,0,0.5,1,1.5],[-3,-2,-1,0,1,2,3],[-4.5,-3,-1.5,0,1.5,3,4.5],[-6,-4,-2,0,2,4,6]'
