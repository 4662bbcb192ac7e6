# @package _global_
# Ablation `dt`: the integration step dt (RK4, control law at every stage), on case3.
# One Hydra multirun; `make ablation-dt` runs it and writes reports/ablations/dt.md:
#   it2exp-run -m experiment=ablation_dt      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/dt/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case3
  - _self_

name: ablation_dt
hydra:
  sweep:
    dir: experiments/ablations/dt
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      sim.dt: '0.0025,0.005,0.01,0.02,0.04'
