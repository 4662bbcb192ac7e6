"""The engine on every plant, and on a plant of the user's, against the reference loop.

Apart from tests/test_engine.py (whose oracles and tolerances these share) because each plant
compiles a kernel of its own: as a file of its own, the two test workers compile them side by
side with test_engine.py's instead of one after the other (a file is one worker's unit).
"""
import numpy as np
import pytest

from it2exp.compiled import simulate
from it2exp.plants import PLANTS, Robot2Dof
from it2exp.plants.robot2dof import arm_forces
from reference_loop import simulate as reference_simulate
from test_engine import assert_close, both, prepared


EXACT_MODEL = ["controller.nominal=exact", "controller.regularization=none", "controller.gamma1=0",
               "controller.gamma2=0"]


@pytest.mark.parametrize("name", sorted(PLANTS))
@pytest.mark.parametrize("model, horizon", [("exact", 1.0), ("fuzzy", 0.02)])
def test_every_plant_with_delay_and_hysteresis_matches_the_reference_loop(name, model, horizon):
    last = len(PLANTS[name].relative_degrees) - 1  # the last drift channel is delayed
    overrides = [f"plant={name}", "delay=paper", f"delay.channels=[{last}]", "hysteresis=case3"] + (
        EXACT_MODEL if model == "exact" else [])
    reference, engine = both(overrides, horizon=horizon)
    assert_close(reference, engine)


class StifferArm(Robot2Dof):
    """A plant of the user's: the arm with G doubled, its own definition (a plug-in)."""

    @staticmethod
    def drift_and_gain(x, k, F, G):
        arm_forces(x, k, 0.0, 0.0, F, G)  # the parent's jitable helper (a class is no numba value)
        for i in range(2):
            for j in range(2):
                G[i, j] = 2.0 * G[i, j]


def test_a_plant_subclass_runs_its_own_definition():
    """A subclass that redefines drift_and_gain gets a kernel of its own: its run follows
    its F, G (checked through the closed loop's one-step response against the reference
    loop of the numpy blocks), not the parent's."""
    plant, controller, scenario, settings, x0, x_hat0, Theta0 = prepared(["experiment=case1", "sim.horizon=0.2"])
    ours = simulate(StifferArm(), controller, scenario, settings, x0, x_hat0, Theta0)
    parent = simulate(plant, controller, scenario, settings, x0, x_hat0, Theta0)
    oracle = reference_simulate(StifferArm(), controller, scenario, settings, x0, x_hat0, Theta0)
    np.testing.assert_allclose(ours.x, oracle.x, rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(ours.x - parent.x)) > 1e-3
