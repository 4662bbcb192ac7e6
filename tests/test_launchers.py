"""Multiruns with Hydra's joblib and submitit_local launchers: one traces.h5 per job, each
with the config of its own overrides."""
from __future__ import annotations

import pytest
import yaml
from omegaconf import OmegaConf

from it2exp import traces

SWEEP = ["approximator=type1,it2", "sim.horizon=0.5", "seeds=2", "n_jobs=1"]


def _check_jobs(sweep_dir, n_jobs: int = 2) -> None:
    jobs = sorted(p for p in sweep_dir.iterdir() if p.is_dir() and p.name.isdigit())
    assert [p.name for p in jobs] == [str(i) for i in range(n_jobs)]
    kinds, hashes = set(), set()
    for job in jobs:
        overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text())
        wanted = dict(o.split("=", 1) for o in overrides)["approximator"]
        meta, runs = traces.read_traces(job / "traces.h5", datasets=["t"])
        cfg = OmegaConf.create(meta["config"])
        assert cfg.approximator.kind == wanted and cfg.sim.horizon == 0.5
        assert list(runs) == ["seed_000000", "seed_000001"]
        assert len(runs["seed_000000"]["datasets"]["t"]) == 51
        assert (job / "metrics.csv").is_file()
        assert not list(job.glob("traces.h5.tmp*"))
        kinds.add(cfg.approximator.kind)
        hashes.add(meta["config_hash"])
    assert kinds == {"type1", "it2"} and len(hashes) == 2


@pytest.mark.slow
def test_joblib_launcher(cli, tmp_path):
    sweep = tmp_path / "joblib"
    proc = cli("-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", *SWEEP, f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr
    _check_jobs(sweep)


@pytest.mark.slow
def test_submitit_local_launcher(cli, tmp_path):
    sweep = tmp_path / "submitit"
    proc = cli("-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10", *SWEEP,
               f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr
    _check_jobs(sweep)


@pytest.mark.slow
def test_basic_launcher_with_fixed_cell_dirs(cli, tmp_path):
    """The layout `make reproduce` relies on: a fixed directory per cell, resumable."""
    sweep = tmp_path / "reproduce"
    args = ["-m", "experiment=case3", "approximator=it2", "controller=iait2f,baseline", "seeds=1",
            "sim.horizon=0.5", "n_jobs=1", f"hydra.sweep.dir={sweep}",
            "hydra.sweep.subdir=${name}/${approximator.kind}-${controller.kind}"]
    proc = cli(*args)
    assert proc.returncode == 0, proc.stderr
    cells = sorted(str(p.parent.relative_to(sweep)) for p in sweep.rglob("traces.h5"))
    assert cells == ["case3/it2-baseline", "case3/it2-iait2f"]
    for cell in cells:
        cfg = OmegaConf.create(traces.read_traces(sweep / cell / "traces.h5", datasets=False)[0]["config"])
        assert f"{cfg.name}/{cfg.approximator.kind}-{cfg.controller.kind}" == cell
    again = cli(*args)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("already complete") == 2
