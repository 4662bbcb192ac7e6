"""The calibration's grid sweep in one process: `it2exp-run --multirun` without Hydra's per-job cost.

    python benchmarks/calibration_sweep.py DIR OVERRIDE ...   (Hydra sweep syntax: key=a,b)

`make calibration` runs ~1900 jobs of ~0.2 s of simulation each; under `it2exp-run -m`
every job is composed twice (the sweep's preflight, then the job), ~1 s each on a loaded
2-core machine, which makes the sweep 5x longer than its simulations. Here the jobs are
split as Hydra's basic sweeper splits them; each distinct choice of config groups
(experiment=case1 approximator=type1 controller=baseline) is composed once, and the value
overrides of each job are set on a copy (the job's first config is checked against a full
composition: the same container, or the sweep stops). Each job then runs through
`it2exp.runner.execute` (the same checks, resume, traces.h5 and metrics.csv as it2exp-run)
into DIR/<name>/<approximator>-<controller>/<its value overrides>, with its overrides as
.hydra/overrides.yaml. A rerun resumes (execute's resume: a complete run of the same config
is kept, not simulated again).
"""
from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import yaml
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from it2exp.compose import compose, conf_dir
from it2exp.runner import execute, write_provenance

NOT_IN_DIRNAME = {"experiment", "approximator", "sim.horizon"}  # named by the directories above, or shared


def jobs(arguments):
    """Each job's overrides (strings), as Hydra's basic sweeper lists them."""
    parsed = OverridesParser.create().parse_overrides(list(arguments))
    return [list(job) for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/calibration_sweep.py", description=__doc__.splitlines()[0])
    p.add_argument("dir")
    p.add_argument("overrides", nargs="+")
    args = p.parse_args(argv)
    parser = OverridesParser.create()
    groups = {d.name for d in conf_dir().iterdir() if d.is_dir()}
    bases, done = {}, 0
    for job in jobs(args.overrides):
        parsed = parser.parse_overrides(job)
        chosen = tuple(o.input_line for o in parsed if o.key_or_group in groups)
        values = [o for o in parsed if o.key_or_group not in groups]
        first = chosen not in bases
        if first:
            bases[chosen] = compose(list(chosen))
        cfg = copy.deepcopy(bases[chosen])
        for o in values:
            OmegaConf.update(cfg, o.key_or_group, o.value(), merge=False)
        if first and OmegaConf.to_container(cfg, resolve=True) != OmegaConf.to_container(compose(job), resolve=True):
            print(f"error: {' '.join(job)}: setting the values on the composed groups differs from composing them",
                  file=sys.stderr)
            return 2
        name = ",".join(sorted(o.input_line for o in parsed if o.key_or_group not in NOT_IN_DIRNAME)) or "default"
        out = Path(args.dir, cfg.name, f"{cfg.approximator.kind}-{cfg.controller.kind}", name)
        execute(cfg, out, "hydra.sweep.dir")
        write_provenance(out, {"overrides.yaml": yaml.safe_dump(job)})
        done += 1
    print(f"calibration_sweep: {done} jobs run into {args.dir} (complete runs resumed)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
