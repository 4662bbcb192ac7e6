# `it2exp-run --help`
app_name: it2exp-run
header: |
  ${hydra.help.app_name}: simulate the H-infinity indirect adaptive interval type-2 fuzzy
  (IAIT2F) controller of Mousavi, Ranjbar-Sahraei & Noroozi over seeds, write traces.h5
  and metrics.csv into the run directory (hydra.run.dir).

  Examples:
    it2exp-run experiment=case3 approximator=type1 controller=baseline seeds=8
    it2exp-run experiment=case1 sim.horizon=5 n_jobs=1 hydra.run.dir=experiments/runs/r1
    it2exp-run -m approximator=type1,it2 experiment=case1,case2,case3
    it2exp-run -m hydra/launcher=joblib approximator=type1,it2
    it2exp-run --cfg job experiment=case2       (print the composed config)
footer: |
  Keys that do not change results: seeds, n_jobs, batch_size, overwrite, name.
  Rerunning a command into the same directory resumes (completed runs are kept; runs of
  other code or damaged are set aside in traces.set-aside.h5); a traces.h5 from a different
  config, or files it2exp-run did not write, are refused (overwrite=true replaces the
  traces, once the new ones are complete). One job writes a directory at a time; after
  kill -9, SIGTERM, Ctrl-C or a full disk the same command resumes.

  Exit codes:
    0      done
    1      a fault in a job: a full disk, a failed multirun job, an unexpected error
    2      bad input, before any work and leaving nothing on disk: a config that does
           not compose or fails a check, or a refused directory (one line:
           error: <key>: <constraint>)
    128+N  interrupted by signal N (130 Ctrl-C, 143 SIGTERM): complete runs kept
  Use --hydra-help for Hydra's own flags (launchers: hydra/launcher=joblib,
  submitit_local, submitit_slurm).
template: |
  ${hydra.help.header}
  == Configuration groups ==
  Compose your configuration from these groups (group=option)

  $APP_CONFIG_GROUPS

  == Config ==
  Override anything in the config (e.g. sim.horizon=5 approximator.sigma=1.5)

  $CONFIG

  ${hydra.help.footer}
