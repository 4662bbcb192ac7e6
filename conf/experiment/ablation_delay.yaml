# @package _global_
# Ablation `delay`: the amplitude of the time-varying delay tau(t) = a sin t on f_2 (case 2: no hysteresis), on case2.
# One Hydra multirun; `make ablation-delay` runs it and writes reports/ablations/delay.md:
#   it2exp-run -m experiment=ablation_delay      (one job per setting x cell, 1 seed each)
# Jobs land in experiments/ablations/delay/<overrides>/ (fixed names: a rerun resumes).
defaults:
  - case2
  - _self_

name: ablation_delay
hydra:
  sweep:
    dir: experiments/ablations/delay
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [experiment, seeds, n_jobs, batch_size, overwrite]
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      delay.amplitude: '0.0,0.04,0.08,0.12,0.16,0.2'
