"""The general class (1): every registered plant runs through the same controller,
simulator, traces and report, with no plant-specific code.

Oracles: convergence of the exact-model loop to zero error (as (53) implies), the
report's figure files for plants with m = 1, 2 and r = (1, 2), and every plant's default
run holding its full default horizon (issue 21, item 4).
"""
import h5py
import numpy as np
import pytest
from omegaconf import OmegaConf

from it2exp.compose import compose
from it2exp.config import ConfigError
from it2exp.experiment import describe, design, run_batch
from it2exp.plants import PLANTS
from it2exp.report import reproduce as report_cli
from it2exp.traces import config_hash, write_meta, write_run

EXACT = ["controller.nominal=exact", "controller.regularization=none",
         "controller.gamma1=0", "controller.gamma2=0"]


def delay_channel(name):
    """The last output channel: f_2 for the two-output plants, f_1 for a SISO one."""
    return f"delay.channels=[{len(design(compose([f'plant={name}'])).plant.relative_degrees) - 1}]"


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_exact_model_tracking_converges_for_every_plant(name):
    r = run_batch(compose([f"plant={name}", "sim.horizon=8"] + EXACT), [0])[0]
    assert r["status"] == "ok"
    t, err = r["datasets"]["t"], np.abs(r["datasets"]["y"] - r["datasets"]["y_ref"])
    early, late = (t >= 0.5) & (t <= 1.5), t >= 7
    assert err[late].max() < 1e-2 * max(err[early].max(), 1e-3), (err[early].max(), err[late].max())


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PLANTS))
def test_fuzzy_loops_run_to_the_end_and_the_report_draws_them(name, tmp_path):
    common = [f"plant={name}", "sim.horizon=2", "delay=paper", delay_channel(name),
              "hysteresis=case3", "name=case3"]
    for approximator, controller in (("it2", "iait2f"), ("type1", "baseline")):
        cfg = compose(common + [f"approximator={approximator}", f"controller={controller}"])
        result = run_batch(cfg, [0])[0]
        assert result["status"] == "ok", (name, approximator, controller, result["diverged_time"])
        path = tmp_path / f"{approximator}-{controller}" / "traces.h5"
        path.parent.mkdir()
        with h5py.File(path, "w") as h5:
            write_meta(h5, config=OmegaConf.to_yaml(cfg), config_hash=config_hash(cfg), meta=describe(cfg), seeds=[0])
            write_run(h5, result)
    written = report_cli.run([tmp_path], tmp_path / "report", errata_path=tmp_path / "ERRATA.md")
    m = design(cfg).plant.m
    drawn = [f for f in written["figures"] if f["number"] != 1]
    assert len(drawn) == 3  # outputs, errors, controls of case 3
    for fig in drawn:
        for ext in ("png", "pdf"):
            assert fig[ext].stat().st_size > 1000
    assert m == len(result["datasets"]["y"][0])


# Seeds of each perturbation for the full-horizon check: x(0) moved by N(0, 0.05^2 I), and
# by 1e-12 (a last-bit replica of the nominal run, conf/perturbation/replicas.yaml).
HORIZON_SEEDS = {"small": [0, 1, 2, 3], "replicas": [0, 1]}


@pytest.mark.parametrize("perturbation", sorted(HORIZON_SEEDS))
@pytest.mark.parametrize("approximator", ["it2", "type1"])
@pytest.mark.parametrize("name", sorted(PLANTS))
def test_default_run_holds_its_full_default_horizon(name, approximator, perturbation):
    """`it2exp-run plant=<name>` with the plant's own defaults (IAIT2F, its sim horizon,
    not a shortened one) ends ok on every seed and still tracks at the end.

    Bound: over the last 5 s, |y_i - y_mi| < A_i / 2, with A_i the reference's amplitude
    (conf/reference/*.yaml). An output that has lost the reference (stalled at 0, drifted
    off, the pendulum fallen over) misses it by at least A_i at the reference's peaks, so
    this separates tracking from a run that merely stayed below the divergence bound
    (belt_mass used to end "ok" with a late |e| of 28)."""
    cfg = compose([f"plant={name}", f"approximator={approximator}", f"perturbation={perturbation}"])
    assert cfg.controller.kind == "iait2f"
    horizon = cfg.sim.horizon
    assert horizon == 20.0  # the default horizon of conf/sim (no plant file shortens it)
    amplitude = np.abs(np.asarray(cfg.reference.amplitude, dtype=float))
    for r in run_batch(cfg, HORIZON_SEEDS[perturbation]):
        assert r["status"] == "ok", (name, approximator, perturbation, r["seed"], r["diverged_time"])
        t = r["datasets"]["t"]
        assert t[-1] == pytest.approx(horizon) and np.all(np.isfinite(r["datasets"]["y"]))
        late = r["metrics"]["max_err_last5"]
        assert np.all(late < amplitude / 2), (name, approximator, perturbation, r["seed"], late, amplitude)


def test_canonical_form_blocks_written_out_by_hand():
    """(10) for r = (1, 2) and r = (3,)."""
    from it2exp.plants import canonical_form
    A, B, C = canonical_form((1, 2))
    np.testing.assert_array_equal(A, [[0, 0, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(B, [[1, 0], [0, 0], [0, 1]])
    np.testing.assert_array_equal(C, [[1, 0], [0, 1], [0, 0]])
    A, B, C = canonical_form((3,))
    np.testing.assert_array_equal(A, [[0, 1, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(B, [[0], [0], [1]])
    np.testing.assert_array_equal(C, [[1], [0], [0]])


@pytest.mark.parametrize("override, key", [
    ("plant.x0=[0.5,0.5]", "plant.x0"),
    ("plant.gains.controller_poles=[[2.0],[-2.0,-3.0]]", "plant.gains.controller_poles"),
    ("plant.gains.observer_poles=[[-20.0]]", "plant.gains.observer_poles"),
    ("plant.theta0.f=[[1,1,1]]", "plant.theta0.f"),
    ("+plant.params.nonsense=1.0", "plant.params"),
])
def test_bad_plant_config_names_the_field(override, key):
    with pytest.raises(ConfigError) as info:
        design(compose(["plant=belt_mass", override]))
    assert info.value.key == key
    assert "belt_mass" in str(info.value) or key.startswith("plant.theta0")
