# @package _global_
# Ablation `rules`: the number of rules M (centres linspace(-3, 3, M), diagonal layout), on case3.
# One Hydra multirun; `make ablation-rules` runs it and writes reports/ablations/rules.md:
#   it2exp-run -m experiment=ablation_rules      (one job per setting x cell, 1 seed each)
# theta0 must have M columns, so each M is a file of experiment/ablation_rules_m/ (centres and
# the paper's theta_g interpolated onto them; m7 is the paper's theta), selected by the sweep.
# Jobs land in experiments/ablations/rules/ablation_rules_m<M>/<approximator>-<controller>/.
defaults:
  - case3
  - _self_
  - ablation_rules_m@_global_: m7

name: ablation_rules
hydra:
  sweep:
    dir: experiments/ablations/rules
    subdir: ${name}/${approximator.kind}-${controller.kind}
  sweeper:
    params:
      approximator: 'type1,it2'
      controller: 'iait2f,baseline'
      experiment/ablation_rules_m@_global_: 'm3,m5,m7,m9,m11'
