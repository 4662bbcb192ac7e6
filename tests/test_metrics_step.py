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
