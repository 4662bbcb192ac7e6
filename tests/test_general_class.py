"""The general class (1): every registered plant runs through the same controller,
simulator, traces and report, with no plant-specific code.

Oracles: convergence of the exact-model loop to zero error (as (53) implies), and the
report's figure files for plants with m = 1, 2 and r = (1, 2).
"""
import h5py
import numpy as np
import pytest
from omegaconf import OmegaConf

from it2exp.compose import compose
from it2exp.config import ConfigError
from it2exp.experiment import describe, design, run_batch
from it2exp.plants import PLANTS
from it2exp.report import cli as report_cli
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
            write_meta(h5, config=OmegaConf.to_yaml(cfg), config_hash=config_hash(cfg), meta=describe(cfg))
            write_run(h5, result)
    written = report_cli.run([tmp_path], tmp_path / "report", errata_path=tmp_path / "ERRATA.md")
    m = design(cfg).plant.m
    drawn = [f for f in written["figures"] if f["number"] != 1]
    assert len(drawn) == 3  # outputs, errors, controls of case 3
    for fig in drawn:
        for ext in ("png", "pdf"):
            assert fig[ext].stat().st_size > 1000
    assert m == len(result["datasets"]["y"][0])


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
