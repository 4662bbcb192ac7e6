"""The Hydra pipeline: every config option composes, the CLI prints its config and help,
runs are reproducible across invocations / n_jobs / batch_size, and resume works after kill -9."""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
from it2exp.compose import compose
from omegaconf import OmegaConf

from it2exp import runner, traces
from it2exp.experiment import check

from conftest import CLI, CONF, TINY
from flush_hook import FlushHook

GROUPS = sorted(p.name for p in CONF.iterdir() if p.is_dir() and p.name != "hydra")
OPTIONS = [(g, f.stem) for g in GROUPS for f in sorted((CONF / g).glob("*.yaml"))]
# Options that only make sense with another one (the pendulum reference has the pendulum's m;
# no approximator is what a comparator takes).
COMPANIONS = {("reference", "pendulum"): ["plant=inverted_pendulum"], ("approximator", "none"): ["controller=pd"]}


def _compose(overrides=()):
    return compose(overrides, config_dir=CONF)


def test_groups_are_the_designed_ones():
    assert set(GROUPS) >= {"plant", "delay", "hysteresis", "approximator", "controller", "reference",
                           "disturbance", "sim", "experiment"}


@pytest.mark.parametrize("group,option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_option_composes_and_checks(group, option):
    cfg = _compose([f"{group}={option}", *COMPANIONS.get((group, option), [])])
    if group == "experiment" and option.startswith("case"):
        assert cfg.name == option  # the paper's cases name their study
    check(cfg)  # the composed config is valid for the plant it selects (no simulation)


def test_paper_settings():
    cfg = _compose(["experiment=case3"])
    g = cfg.plant.gains
    assert np.array_equal(g.K_C, [[20, 0], [20, 0], [0, 5], [0, 5]])
    assert np.array_equal(g.K_C_printed, np.asarray(g.K_C)[:, ::-1])  # errata 1: columns swapped
    assert np.array_equal(g.K_O, [[80, 0], [800, 0], [0, 80], [0, 800]])
    assert cfg.plant.x0 == [1, 1, 0.5, 0] and cfg.plant.xhat0 == [1, 0, 0.5, 0]
    assert np.array_equal(cfg.plant.theta0.g[1][1], [-6, 4, 0, 6, 18, 9, 7])  # theta_g22
    assert (cfg.delay.kind, cfg.delay.amplitude, cfg.delay.omega, list(cfg.delay.channels)) == ("sinusoidal", 0.04, 1.0, [1])
    h = cfg.hysteresis
    assert (h.enabled, h.alpha, h.c, h.b1) == (True, 0.3, 1.0, 1.0)
    c = cfg.controller
    assert (c.rho, c.R_scale, c.gamma0, c.gamma1, c.gamma2) == (0.04, 2.0, 2.0, 5.0, 15.0)
    assert (cfg.sim.dt, cfg.sim.horizon) == (0.01, 20.0)
    case1 = _compose(["experiment=case1"])
    assert case1.delay.kind == "none" and not case1.hysteresis.enabled
    assert _compose(["experiment=case2"]).delay.kind == "sinusoidal"


def test_integer_matrices_from_the_command_line_compose():
    cfg = _compose(["plant.gains.K_C=[[20,0],[20,0],[0,5],[0,5]]"])
    check(cfg)


def test_cfg_job_prints_the_resolved_config(cli):
    proc = cli("--cfg", "job", "experiment=case3", "approximator=type1")
    assert proc.returncode == 0, proc.stderr
    cfg = OmegaConf.create(proc.stdout)
    assert cfg.name == "case3" and cfg.approximator.kind == "type1" and cfg.hysteresis.enabled
    assert "K_C:" in proc.stdout and "hydra" not in cfg


def test_other_conf_dir_by_env_var_and_config_dir(cli, cli_env, tmp_path):
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    (conf / "sim" / "default.yaml").write_text((CONF / "sim" / "default.yaml").read_text() + "horizon: 7.0\n")
    proc = subprocess.run([str(CLI), "--cfg", "job", "-p", "sim.horizon"], env={**cli_env, "IT2EXP_CONF_DIR": str(conf)},
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "7.0", (proc.stdout, proc.stderr)
    extra = tmp_path / "extra" / "experiment"
    extra.mkdir(parents=True)
    (extra / "mystudy.yaml").write_text("# @package _global_\nname: mystudy\nsim:\n  horizon: 3.0\n")
    proc = cli("--config-dir", extra.parent, "--cfg", "job", "experiment=mystudy")
    assert proc.returncode == 0, proc.stderr
    cfg = OmegaConf.create(proc.stdout)
    assert cfg.name == "mystudy" and cfg.sim.horizon == 3.0


def test_help_lists_groups_and_options(cli):
    proc = cli("--help")
    assert proc.returncode == 0, proc.stderr
    for group in GROUPS:
        options = sorted(o for g, o in OPTIONS if g == group)
        assert re.search(rf"^{group}: {', '.join(options)}$", proc.stdout, re.M), group


def _datasets(path: Path) -> dict:
    _, runs = traces.read_traces(path)
    return runs


def _assert_identical(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for rid in a:
        ra, rb = a[rid], b[rid]
        assert ra["status"] == rb["status"]
        assert set(ra["datasets"]) == set(rb["datasets"])
        for name in ra["datasets"]:
            assert np.array_equal(ra["datasets"][name], rb["datasets"][name], equal_nan=True), (rid, name)
        for name in ra["metrics"]:
            assert np.array_equal(ra["metrics"][name], rb["metrics"][name], equal_nan=True), (rid, name)


@pytest.mark.slow
def test_bit_identical_across_invocations_n_jobs_and_batch_size(cli, tmp_path):
    common = ["experiment=case3", "seeds=3", "sim.horizon=0.5"]
    dirs = {}
    for label, extra in {"a": ["n_jobs=1"], "b": ["n_jobs=1"], "c": ["n_jobs=2", "batch_size=1"]}.items():
        dirs[label] = tmp_path / label
        proc = cli(*common, *extra, f"hydra.run.dir={dirs[label]}")
        assert proc.returncode == 0, proc.stderr
    a = _datasets(dirs["a"] / "traces.h5")
    assert len(a) == 3
    _assert_identical(a, _datasets(dirs["b"] / "traces.h5"))
    _assert_identical(a, _datasets(dirs["c"] / "traces.h5"))
    hashes = {h5py.File(d / "traces.h5", "r").attrs["config_hash"] for d in dirs.values()}
    assert len(hashes) == 1
    assert "on 2 threads" in proc.stdout  # "c": two worker threads


def test_rerun_resumes_extends_and_sets_aside_runs_of_other_code(cli, tmp_path):
    out = tmp_path / "run"
    args = ["experiment=case3", "approximator=it2", *TINY, f"hydra.run.dir={out}"]
    proc = cli(*args, "seeds=2")
    assert proc.returncode == 0, proc.stderr
    before = _datasets(out / "traces.h5")
    stamp = (out / "traces.h5").stat().st_mtime_ns

    proc = cli(*args, "seeds=2", "n_jobs=2", "batch_size=7")  # neither changes the config hash
    assert proc.returncode == 0, proc.stderr
    assert "already complete" in proc.stdout and (out / "traces.h5").stat().st_mtime_ns == stamp

    with h5py.File(out / "traces.h5", "a") as h5:
        assert len(h5["runs/seed_000001"].attrs["code_fingerprint"]) == 16
        h5["runs/seed_000001"].attrs["code_fingerprint"] = "0123456789abcdef"  # as if from another version
    proc = cli(*args, "seeds=3")
    assert proc.returncode == 0, proc.stderr
    assert "set aside 1 complete runs (other code (0123456789abcdef); seeds 1)" in proc.stdout
    assert "2 simulated now, 1 resumed" in proc.stdout
    with h5py.File(out / runner.SET_ASIDE, "r") as h5:  # kept, not deleted
        assert list(h5["runs"]) == ["seed_000001.0123456789abcdef"]
    after = _datasets(out / "traces.h5")
    assert list(after) == ["seed_000000", "seed_000001", "seed_000002"]
    _assert_identical(before, {k: after[k] for k in before})
    assert traces.completed_seeds(out / "traces.h5", {"code_fingerprint": runner.code_fingerprint()}) == [0, 1, 2]
    assert len(traces.metrics_frame(out / "traces.h5")) == 3
    assert not list(out.glob("*.tmp*"))


def test_overwrite_replaces_a_different_config(cli, small_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(small_run, out)
    proc = cli("experiment=case1", "seeds=1", *TINY, "overwrite=true", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    meta, runs = traces.read_traces(out / "traces.h5")
    assert OmegaConf.create(meta["config"]).name == "case1" and list(runs) == ["seed_000000"]


@pytest.mark.slow
def test_resume_after_kill_9(cli, cli_env, tmp_path):
    """kill -9 of `it2exp-run experiment=case3 seeds=6 batch_size=1 n_jobs=2` held right
    after its second flushed batch (the runner's FIFO hook, tests/flush_hook.py: the kill
    lands mid-run at any load): traces.h5.tmp holds those 2 runs, no traces.h5; the same
    command resumes them and the 6 runs equal, bit for bit, an uninterrupted job's."""
    args = ["experiment=case3", "seeds=6", "sim.horizon=2.0", "batch_size=1", "n_jobs=2"]
    ref = tmp_path / "ref"  # uninterrupted, in two batches of 3 (a run does not depend on its batch)
    proc = cli(*args, "batch_size=3", f"hydra.run.dir={ref}")
    assert proc.returncode == 0, proc.stderr

    out = tmp_path / "killed"
    hook = FlushHook(tmp_path, cli_env)
    victim = subprocess.Popen([str(CLI), *args, f"hydra.run.dir={out}"], env=hook.env, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert hook.wait(2, victim) == (2, 6)
        os.killpg(victim.pid, signal.SIGKILL)
        victim.wait(timeout=600)
    finally:
        if victim.poll() is None:
            os.killpg(victim.pid, signal.SIGKILL)
    assert victim.returncode == -signal.SIGKILL
    assert not (out / "traces.h5").exists() and (out / "traces.h5.tmp").exists()
    kept = traces.completed_seeds(out / "traces.h5.tmp")
    assert len(kept) == 2 and set(kept) <= set(range(6))  # the two batches flushed first (threads: any two)

    proc = cli(*args, f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    assert "(0 diverged; 4 simulated now, 2 resumed)" in proc.stdout
    assert sorted(p.name for p in out.iterdir() if "traces" in p.name) == ["traces.h5"]  # no leftovers
    _assert_identical(_datasets(ref / "traces.h5"), _datasets(out / "traces.h5"))
