"""Convergence in the step: halving dt moves every IAE/IAU of the paper's controller < 2 %.

Run for the three cases with both approximators under the IAIT2F controller. The baseline cells are left out on purpose: their loops
amplify last-bit differences (halving dt moves their numbers by 2–380 %), which
reports/FINDINGS.md states as a result.
"""
import numpy as np
import pytest

from it2exp.compose import compose
from it2exp.experiment import run_batch


def metrics(overrides):
    r = run_batch(compose(overrides), [0])[0]
    assert r["status"] == "ok"
    return np.concatenate([r["metrics"]["IAE"], r["metrics"]["IAU"]])


@pytest.mark.slow
@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
@pytest.mark.parametrize("approximator", ["it2", "type1"])
def test_halving_dt_changes_iait2f_metrics_by_less_than_2_percent(case, approximator):
    cell = [f"experiment={case}", f"approximator={approximator}", "controller=iait2f"]
    coarse, fine = metrics(cell + ["sim.dt=0.01"]), metrics(cell + ["sim.dt=0.005"])
    assert np.max(np.abs(fine / coarse - 1)) < 0.02
