# Primary config of `it2exp-run` (schema: it2exp.config.AppConfig, registered in Hydra's
# ConfigStore as `it2exp_schema` by it2exp.runner, so a wrong type or an unknown key fails
# at composition). Print the composed result with `it2exp-run --cfg job`.
#
# Order: the schema first, then this file (_self_), then one option per group; the groups
# override the values here, and `experiment` (last, `# @package _global_`) overrides all.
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

# Study name: the first level of the output directory. Experiment files set it.
name: default
# An int N means seeds 0..N-1; a list means exactly those seeds, e.g. seeds=[3,7].
seeds: 1
# Workers (threads of the it2exp-run process: the engine releases the GIL), and runs per batched
# simulator call; the batches are spread over the workers (a single batch, or n_jobs=1, runs
# in this process).
# Neither changes any result; nor do `seeds`, `overwrite` and `name` (they are left out
# of the config hash that guards an output directory).
n_jobs: 2
batch_size: 64
# Replace a traces.h5 written with a different config in the output directory.
overwrite: false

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
    name: it2exp-run
    chdir: false
  callbacks:
    # Validates the config and the output directory before Hydra creates it
    # (one-line `error: <key>: <constraint>`, exit code 2).
    preflight:
      _target_: it2exp.runner.Preflight
