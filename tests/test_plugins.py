"""Plants and controllers as plug-ins, used from a directory outside the repository.

The study under examples/my_study (a Duffing plant, a PD-feedforward comparator and a
σ-modification of (44)) is copied to a temporary directory, its modules put on
PYTHONPATH, and run by `it2exp-run --config-dir` for the full horizon; the law variant is
checked against its defining property, and each preflight check a plug-in gets
(docs/extending.md) is one line `error: <key>: ...`, exit code 2, no directory.
"""
from __future__ import annotations

import math
import re
import shutil
import subprocess
import textwrap

import numpy as np
import pandas as pd
import pytest

from conftest import CLI, REPO, cli_environment

STUDY = REPO / "examples" / "my_study"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """examples/my_study copied outside the repository, with a module of broken plants."""
    root = tmp_path_factory.mktemp("outside") / "my_study"
    shutil.copytree(STUDY, root)
    (root / "badplants.py").write_text(textwrap.dedent('''
        import numpy as np
        from duffing import Duffing

        class WrongShape(Duffing):
            @staticmethod
            def drift_and_gain(x, k, F, G):
                F[0], F[1] = x[1], 0.0  # m = 1: there is no F[1]
                G[0, 0] = k.b

        class InfiniteAtStart(Duffing):
            @staticmethod
            def drift_and_gain(x, k, F, G):
                F[0] = 1.0 / (x[0] - 0.2)  # x(0) = [0.2, 0]: finite at 0, infinite at x(0)
                G[0, 0] = k.b

        class SingularAtStart(Duffing):
            @staticmethod
            def drift_and_gain(x, k, F, G):
                F[0] = 0.0 * x[0]
                G[0, 0] = k.b * (x[0] - 0.2)  # zero at x(0)

        def helper(p):  # plain Python: numba cannot call it
            return -p

        class NotCompilable(Duffing):
            @staticmethod
            def drift_and_gain(x, k, F, G):
                F[0] = helper(x[0])
                G[0, 0] = k.b
    '''))
    return root


def run(study, *args, cwd=None):
    env = dict(cli_environment(), PYTHONPATH=str(study))
    return subprocess.run([str(CLI), "--config-dir", str(study), *map(str, args)], cwd=cwd or study.parent, env=env,
                          capture_output=True, text=True, timeout=900)


@pytest.mark.parametrize("controller", ["iait2f", "pd_feedforward", "sigma_mod"])
@pytest.mark.slow  # full-horizon CLI runs in subprocesses
def test_the_examples_run_from_outside_the_repository_for_the_full_horizon(study, controller):
    out = study.parent / "runs" / controller
    proc = run(study, "plant=duffing", f"controller={controller}", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    metrics = pd.read_csv(out / "metrics.csv")
    assert list(metrics.status) == ["ok"]
    assert math.isfinite(metrics.IAE_1[0]) and metrics.IAE_1[0] < 0.5  # |y_m| ≤ 0.105 over 20 s: tracking
    print(f"{controller}: IAE_1 {metrics.IAE_1[0]:.4f}, IAU_1 {metrics.IAU_1[0]:.4f}")


@pytest.mark.slow  # full-horizon CLI runs in subprocesses
def test_a_multirun_over_the_users_controllers(study):
    out = study.parent / "sweep"
    proc = run(study, "--multirun", "plant=duffing", "controller=iait2f,pd_feedforward", "sim.horizon=2",
               f"hydra.sweep.dir={out}")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir() if (p / "traces.h5").exists()) == ["0", "1"]


def test_sigma_modification_keeps_theta_f_bounded_without_the_projection(study, monkeypatch):
    """σ-modification's defining property: with the projection (46) out of reach (D1 = 1e12)
    and a fast θ_f law (γ₁ = 200), d/dt ½‖Θ₁‖² ≤ γ₁ ‖ξ‖ ‖Cᵀe‖ ‖Θ₁‖ − σ‖Θ₁‖² with ‖ξ‖ ≤ 1,
    so ‖Θ₁(t)‖ ≤ max(‖Θ₁(0)‖, γ₁ sup‖Cᵀe‖ / σ); and σ = 0 is the IAIT2F law bit for bit."""
    from it2exp import api

    monkeypatch.syspath_prepend(str(study))
    common = ["plant=duffing", "sim.horizon=10", "controller.gamma1=200", "controller.D1=1e12",
              "plant.theta0.f=[[0,0,0,0,0,0,0]]"]  # Θ₁(0) = 0: the bound is γ₁ sup‖Cᵀe‖ / σ
    sigma = 2.0
    runs = api.simulate([*common, "controller=sigma_mod", f"controller.params.sigma={sigma}"], seeds=[0],
                        config_dirs=[study])
    traces = runs.traces
    theta1 = traces.query("quantity == 'theta1_norm'").value.to_numpy()
    y = traces.query("quantity == 'y'").value.to_numpy()
    y_hat = traces.query("quantity == 'x_hat' and channel == 'p'").value.to_numpy()
    bound = max(theta1[0], 200 * np.max(np.abs(y - y_hat)) / sigma)
    assert np.all(theta1 <= bound * (1 + 1e-6)), (theta1.max(), bound)
    plain = api.simulate([*common, "controller=iait2f"], seeds=[0], config_dirs=[study])
    unleaked = api.simulate([*common, "controller=sigma_mod", "controller.params.sigma=0"], seeds=[0],
                            config_dirs=[study])
    assert np.array_equal(plain.traces.value.to_numpy(), unleaked.traces.value.to_numpy())
    assert theta1[-1] < plain.traces.query("quantity == 'theta1_norm'").value.to_numpy()[-1]  # the leakage acts


@pytest.mark.parametrize("overrides, key, words", [
    (["plant._target_=badplants.WrongShape"], "plant._target_", "drift_and_gain fails .*IndexError"),
    (["plant._target_=badplants.InfiniteAtStart"], "plant.x0", r"leaves F\[0\] non-finite .*x\(0\)"),
    (["plant._target_=badplants.SingularAtStart"], "plant.x0", r"singular G at x\(0\)"),
    (["plant._target_=badplants.NotCompilable"], "plant._target_", "NotCompilable.drift_and_gain .*numba cannot compile"),
    (["plant._target_=nosuchmodule.Plant"], "plant._target_", "cannot import 'nosuchmodule.Plant'"),
    (["plant._target_=collections.OrderedDict"], "plant._target_", "must be a subclass of it2exp.plants.base.Plant"),
    (["controller._target_=duffing.Duffing"], "controller._target_", "must be a subclass of .*ControllerPlugin"),
    (["plant.x0=[0.5]"], "plant.x0", "needs 2 initial states"),
    (["reference=sin"], "reference.amplitude", "has 1 outputs, the reference gives 2"),
    (["plant.gains.observer_poles=[[-20.0,-25.0,-30.0]]"], "plant.gains.observer_poles", ""),
    (["+controller.params.sigma=0.1"], "controller.params", "takes no params"),
    (["controller=sigma_mod", "+controller.params.rate=1"], "controller.params.rate", "is not a parameter"),
    (["controller=sigma_mod", "controller.params.sigma=-1"], "controller.params", "sigma must be >= 0"),
])
def test_a_plug_in_gets_one_line_at_preflight_and_no_directory(study, overrides, key, words):
    out = study.parent / "refused"
    proc = run(study, "plant=duffing", *overrides, f"hydra.run.dir={out}")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}: "), proc.stderr
    assert re.search(words, lines[0]), lines[0]
    assert not out.exists()


def test_the_python_api_gives_the_numbers_of_the_cli(study, tmp_path, monkeypatch):
    """api.simulate and it2exp-run: the same metrics, bit for bit, for a user's plant."""
    from it2exp import api

    out = tmp_path / "cli"
    proc = run(study, "plant=duffing", "sim.horizon=3", "seeds=[4,5]", "perturbation=small", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    cli = pd.read_csv(out / "metrics.csv")
    monkeypatch.syspath_prepend(str(study))
    runs = api.simulate(["plant=duffing", "sim.horizon=3", "perturbation=small"], seeds=[4, 5], config_dirs=[study])
    assert list(runs.metrics.seed) == [4, 5]
    for column in ("IAE_1", "IAU_1", "RMSE_1"):
        assert np.array_equal(runs.metrics[column].to_numpy(), cli[column].to_numpy()), column
    assert set(runs.traces.columns) == {"seed", "t", "quantity", "channel", "unit", "value"}
    assert set(runs.traces.query("quantity == 'y'").unit) == {"m"}


def test_a_kernel_cache_that_cannot_be_written_is_one_line(study, tmp_path):
    blocked = tmp_path / "blocked"
    blocked.write_text("a file, not a directory")
    env = dict(cli_environment(), PYTHONPATH=str(study), IT2EXP_KERNEL_DIR=str(blocked / "kernels"))
    out = tmp_path / "run"
    proc = subprocess.run([str(CLI), "--config-dir", str(study), "plant=duffing", f"hydra.run.dir={out}"], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: IT2EXP_KERNEL_DIR: "), proc.stderr
    assert not out.exists()


def test_keys_added_for_plug_ins_keep_the_config_hash_at_their_neutral_value():
    """plant._target_, controller._target_ and controller.params at their defaults hash as a
    config written before they existed (without them), so old run directories resume; any
    other value changes the hash."""
    from omegaconf import OmegaConf

    from it2exp import traces
    from it2exp.compose import compose

    container = OmegaConf.to_container(compose(["experiment=case3"]), resolve=True)
    before = {**container, "plant": {k: v for k, v in container["plant"].items() if k != "_target_"},
              "controller": {k: v for k, v in container["controller"].items() if k not in ("_target_", "params")}}
    assert traces.config_hash(container) == traces.config_hash(before)
    moved = {**container, "controller": {**container["controller"], "params": {"sigma": 0.1}}}
    assert traces.config_hash(moved) != traces.config_hash(container)
    targeted = {**container, "plant": {**container["plant"], "_target_": "it2exp.plants.Robot2Dof"}}
    assert traces.config_hash(targeted) != traces.config_hash(container)


def test_theorem_one_is_checked_on_the_users_plant(study):
    """it2exp-report theory --config-dir: the conditions of Sect. 4 for the Duffing plant,
    where A − B K_Cᵀ has the poles plant/duffing.yaml asks for (−4, −5)."""
    env = dict(cli_environment(), PYTHONPATH=str(study))
    proc = subprocess.run([str(CLI.with_name("it2exp-report")), "theory", "--config-dir", str(study), "plant=duffing"],
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "| A − B K_Cᵀ is Hurwitz | (13) | holds | 4 | eigenvalues -4+0j, -5+0j" in proc.stdout
    assert "| P₂B = C | (14) | **fails**" in proc.stdout  # relative degree 2, as the arm (errata 4)
