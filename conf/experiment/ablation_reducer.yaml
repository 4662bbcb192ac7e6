# @package _global_
# Ablation `reducer`: the type reducer of the IT2 approximator (type-1 has none), on case3.
# One Hydra multirun; `make ablation-reducer` runs it and writes reports/ablations/reducer.md:
#   it2exp-run -m experiment=ablation_reducer      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/reducer/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_reducer
hydra:
  sweep:
    dir: experiments/ablations/reducer
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'it2'
      controller: 'iait2f,baseline'
      approximator.reducer: 'km,eiasc,nie_tan'
