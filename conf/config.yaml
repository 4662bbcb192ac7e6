# Primary config of `it2exp-run` (schema: it2exp.config.AppConfig, registered in Hydra's
# ConfigStore as `it2exp_schema` by it2exp.runner, so a wrong type or an unknown key fails
# at composition). Print the composed result with `it2exp-run --cfg job`.
#
# Order: the schema first (it holds every default), then this file (_self_), then one
# option per group, each stating only what differs from the schema; `experiment` (last,
# `# @package _global_`) overrides all.
defaults:
  - it2exp_schema
  - _self_
  - reference: sin  # reference and sim before plant, so that a plant file can override them
  - sim: default  # (see plant/inverted_pendulum.yaml, plant/belt_mass.yaml)
  - plant: robot2dof
  - delay: none
  - hysteresis: none
  - approximator: it2
  - controller: iait2f
  - disturbance: none
  - noise: none         # measurement noise on y (disturbance.noise_std)
  - uncertainty: none   # per-seed plant parameter uncertainty (plant.uncertainty)
  - perturbation: none  # per-seed x(0) perturbation (plant.x0_noise_std)
  - experiment: null
  - override hydra/help: it2exp

# The top-level keys (name, seeds, n_jobs, batch_size, overwrite) keep the schema's
# defaults, documented there (it2exp.config.AppConfig); experiment files and the command
# line set them.

hydra:
  run:
    # Relative to the directory `it2exp-run` is started from.
    dir: experiments/runs/${name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    # `name` here is the one of the command line / primary config, not of each job;
    # give a sweep its own with `name=mystudy`.
    dir: experiments/sweeps/${name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    name: it2exp-run  # its log: <output dir>/it2exp-run.log (it2exp.runner.LOG)
    chdir: false
  # it2exp-run writes .hydra/ itself, once traces.h5 is complete (it2exp.runner.write_provenance):
  # Hydra would write it before the job is checked, over the provenance of the runs there.
  output_subdir: null
  callbacks:
    # Validates the config and the output directory before Hydra creates it
    # (one-line `error: <key>: <constraint>`, exit code 2).
    preflight:
      _target_: it2exp.runner.Preflight
