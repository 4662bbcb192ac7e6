"""IAE and IAU are integrated by the loop at the simulation step (issue 27.6): they do not
depend on sim.record_every, and equal the trapezoid rule over every step of a run recorded
at every step (numpy's np.trapezoid on the traces, an independent summation)."""
from __future__ import annotations

import numpy as np
import pytest

from it2exp.compose import compose
from it2exp.experiment import run_batch


@pytest.mark.parametrize("case", [["experiment=case3"], ["plant=belt_mass", "sim.horizon=4"],
                                  ["experiment=case2", "controller=pd"]], ids=["case3", "belt_mass", "case2-pd"])
def test_iae_and_iau_do_not_depend_on_what_is_recorded(case):
    full = run_batch(compose([*case, "sim.record_every=1"]), [0, 1])
    t = full[0]["datasets"]["t"]
    for run in full:
        d = run["datasets"]
        trapezoid_iae = np.trapezoid(np.abs(d["y"] - d["y_ref"]), t, axis=0)
        trapezoid_iau = np.trapezoid(np.abs(d["u"]), t, axis=0)
        np.testing.assert_allclose(run["metrics"]["IAE"], trapezoid_iae, rtol=1e-12)
        np.testing.assert_allclose(run["metrics"]["IAU"], trapezoid_iau, rtol=1e-12)
    steps = len(t) - 1
    for every in (4, steps // 8, steps):
        sparse = run_batch(compose([*case, f"sim.record_every={every}"]), [0, 1])
        assert len(sparse[0]["datasets"]["t"]) == steps // every + 1
        for a, b in zip(full, sparse):
            for name in ("IAE", "IAU", "IAE_mean", "IAU_mean"):
                np.testing.assert_allclose(b["metrics"][name], a["metrics"][name], rtol=1e-12, err_msg=name)


@pytest.mark.parametrize("case", [["experiment=case3", "controller=pd", "reference.amplitude=[30,30]"],
                                  ["experiment=case3", "reference.amplitude=[10,10]", "sim.divergence_bound=19"]],
                         ids=["pd-large-reference", "iait2f-tight-bound"])
def test_divergence_is_detected_at_the_step_whatever_is_recorded(case):
    """(not in the issue) A run that leaves the divergence bound between two recorded steps:
    its status and diverged_time (a step time, here not on the record_every=50 grid of
    0.5 s) are those of the run recorded at every step, and diverged runs have no IAE."""
    full = run_batch(compose([*case, "sim.horizon=5", "sim.record_every=1"]), [0, 1])
    assert all(r["status"] == "diverged" for r in full)
    times = [r["diverged_time"] for r in full]
    assert all(0 < t < 5 and abs(t / 0.5 - round(t / 0.5)) > 1e-6 for t in times), times
    for every in (4, 50):
        sparse = run_batch(compose([*case, "sim.horizon=5", f"sim.record_every={every}"]), [0, 1])
        assert [r["status"] for r in sparse] == ["diverged", "diverged"]
        assert [r["diverged_time"] for r in sparse] == times
        assert all(np.isnan(r["metrics"]["IAE"]).all() for r in sparse)
