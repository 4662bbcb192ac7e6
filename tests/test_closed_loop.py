"""The closed loop: exact-model convergence and (53), batching, projection, printed readings.

(The projection's own properties are tested on the loop's function in test_engine.py.)

Oracles: the tracking-error dynamics (53) evaluated on the traces by central
differences (independent of the simulator's stage arithmetic), convergence to zero,
single runs against a batch, and the eigenvalues of the printed K_C.
"""
import numpy as np
import pytest

from it2exp.compose import compose
from it2exp.config import ConfigError
from it2exp.experiment import draw_scenario, design, run_batch
from it2exp.compiled import simulate

EXACT = ["controller.nominal=exact", "controller.regularization=none",
         "controller.gamma1=0", "controller.gamma2=0"]


def run(overrides, seeds=(0,)):
    return run_batch(compose(overrides), list(seeds))


def residual_of_53(dt, horizon):
    """max |dê/dt − [(A − BK_Cᵀ)ê − K_OCᵀe]| over t ≥ 0.1 s, dê/dt by central differences."""
    cfg = compose(EXACT + [f"sim.horizon={horizon}", f"sim.dt={dt}"])
    d = design(cfg)
    r = run_batch(cfg, [0])[0]["datasets"]
    t, x, x_hat = r["t"], r["x"], r["x_hat"]
    x_d = np.stack([d.reference.desired(tk)[0] for tk in t])
    e_hat, e = x_d - x_hat, x - x_hat
    c = d.controller
    lhs = (e_hat[2:] - e_hat[:-2]) / (2 * dt)
    rhs = (e_hat @ (c.A - c.B @ c.K_C.T).T - e @ c.C @ c.K_O.T)[1:-1]
    late = t[1:-1] >= 0.1
    return np.abs(lhs - rhs)[late].max(), np.abs(rhs)[late].max(), r


def test_exact_model_tracking_error_obeys_53_and_converges():
    """With F₀₁ = F, G₀ = G and no adaptation of Θ, ê' = (A − BK_Cᵀ)ê − K_OCᵀe (53).

    The central-difference residual is O(dt²): it must fall ≈ 4× when dt halves (it
    would not if (53) failed), and both tracking and observer errors must vanish.
    """
    coarse, scale, _ = residual_of_53(0.01, 2)
    fine, _, _ = residual_of_53(0.005, 2)
    assert fine < 0.3 * coarse and fine < 5e-3 * scale
    _, _, r = residual_of_53(0.01, 10)
    early, late = (r["t"] >= 1) & (r["t"] <= 2), r["t"] >= 8
    for err in (np.abs(r["y"] - r["y_ref"]), np.abs(r["x"] - r["x_hat"])):  # tracking, observer
        assert err[late].max() < 1e-3 * err[early].max()


def test_batch_gives_bitwise_the_single_runs():
    overrides = ["sim.horizon=1", "disturbance=sinusoids", "disturbance.amplitude=0.5",
                 "disturbance.noise_std=0.001", "plant.x0_noise_std=0.05", "+plant.uncertainty.me=0.1"]
    batch = run(overrides, seeds=(3, 1, 7))
    for res in batch:
        single = run(overrides, seeds=(res["seed"],))[0]
        for name, value in res["datasets"].items():
            assert np.array_equal(value, single["datasets"][name], equal_nan=True), name
    assert not np.array_equal(batch[0]["datasets"]["y"], batch[1]["datasets"]["y"])


def test_projection_keeps_parameter_norms_inside_small_balls():
    """D₁, D₂ below the initial norms: Θ is put on the sphere and must stay in the ball."""
    cfg = compose(["sim.horizon=5"])
    Theta0 = design(cfg).Theta0
    D1, D2 = 0.9 * np.linalg.norm(Theta0[:2]), 0.9 * np.linalg.norm(Theta0[2:])
    r = run(["sim.horizon=5", f"controller.D1={D1}", f"controller.D2={D2}"])[0]["datasets"]
    assert r["theta1_norm"][1:].max() <= D1 * (1 + 1e-12)
    assert r["theta2_norm"][1:].max() <= D2 * (1 + 1e-12)
    free = run(["sim.horizon=5"])[0]["datasets"]
    assert free["theta1_norm"].max() > D1 and free["theta2_norm"].max() > D2


def test_printed_kc_is_refused_and_runs_unstable_on_request():
    with pytest.raises(ConfigError, match=r"plant.gains.*not Hurwitz"):
        design(compose(["plant.gains.K_C=[[0,20],[0,20],[5,0],[5,0]]"]))
    d = design(compose(["errata.kc=printed"]))
    assert d.report["eig_A_BKc"].real.max() == pytest.approx(10.916, abs=1e-3)
    r = run(EXACT + ["errata.kc=printed", "sim.horizon=5"])[0]
    assert r["status"] == "diverged" or np.abs(r["datasets"]["y"] - r["datasets"]["y_ref"]).max() > 10


def test_zero_order_hold_destabilises_the_exact_model_loop():
    """Holding u over each 0.01 s step breaks this high-gain loop; RK4 stages do not."""
    continuous = run(EXACT + ["sim.horizon=5"])[0]
    held = run(EXACT + ["sim.horizon=5", "sim.method=zoh"])[0]
    assert continuous["status"] == "ok"
    err = np.abs(continuous["datasets"]["y"] - continuous["datasets"]["y_ref"])[-100:].max()
    assert err < 1e-3
    assert held["status"] == "diverged" or np.nanmax(np.abs(held["datasets"]["y"] - held["datasets"]["y_ref"])) > 100 * err


@pytest.mark.parametrize("override, key", [
    ("controller.D1=0", "controller.D1"),
    ("controller.D2=-1", "controller.D2"),
    ("sim.dt=0", "sim.dt"),
    ("sim.dt=-0.01", "sim.dt"),
    ("sim.horizon=0", "sim.horizon"),
    ("sim.horizon=1.005", "sim.horizon"),
    ("plant.gains.K_O=[[80,0],[800,0]]", "plant.gains.K_O"),
    ("plant.gains.K_C=[[.nan,0],[20,0],[0,5],[0,5]]", "plant.gains.K_C"),
    ("plant.gains.K_C=[[-20,0],[20,0],[0,5],[0,5]]", "plant.gains"),
    ("approximator.sigma=0", "approximator.sigma"),
    ("hysteresis.c=0", "hysteresis.c"),
])
def test_bad_input_names_the_key_before_simulating(override, key):
    with pytest.raises(ConfigError) as info:
        design(compose([override]))
    assert info.value.key.startswith(key)


def test_singular_gain_estimate_without_regularisation_is_refused():
    zeros = "[[[0,0,0,0,0,0,0],[0,0,0,0,0,0,0]],[[0,0,0,0,0,0,0],[0,0,0,0,0,0,0]]]"
    with pytest.raises(ConfigError, match="singular"):
        design(compose(["controller.regularization=none", f"plant.theta0.g={zeros}"]))
    design(compose([f"plant.theta0.g={zeros}"]))  # regularised: allowed


def gain_estimate_error(sign):
    """Mean |Ĝ(x̂) − G(x)| along a 10 s case-1 run, with Θ(0) and with the adapted Θ."""
    cfg = compose(["experiment=case1", "sim.horizon=10", f"errata.adapt_sign={sign}"])
    d = design(cfg)
    scenario, x0, x_hat0, plant = draw_scenario(cfg, d, [0])
    r = simulate(plant, d.controller, scenario, d.settings, x0, x_hat0, d.Theta0[None].copy())
    x, x_hat = r.x[0], r.x_hat[0]
    G = plant.input_gain(x)

    def error(Theta):
        _, G_hat, _, _ = d.controller.approximations(x_hat, np.broadcast_to(Theta, (len(x_hat),) + Theta.shape))
        return np.mean(np.abs(G_hat - G))
    return error(d.Theta0), error(r.Theta_final[0])


@pytest.mark.slow
def test_adaptation_sign_moves_the_estimate_towards_the_plant():
    """Errata 2: the derived sign lowers the gain-approximation error, the printed one raises it."""
    before, after = gain_estimate_error("derived")
    assert after < 0.98 * before
    before, after = gain_estimate_error("printed")
    assert after > 1.02 * before


def test_a_diverging_run_is_frozen_and_the_rest_of_the_batch_goes_on():
    cfg = compose(["experiment=case3", "sim.horizon=1", "sim.divergence_bound=1e4"])
    d = design(cfg)
    scenario, x0, x_hat0, plant = draw_scenario(cfg, d, [0, 1])
    x0[1] = [300.0, 0.0, -300.0, 0.0]  # far outside anything the loop can hold
    Theta0 = np.broadcast_to(d.Theta0, (2,) + d.Theta0.shape).copy()
    batch = simulate(plant, d.controller, scenario, d.settings, x0, x_hat0, Theta0)
    alone = simulate(plant, d.controller, scenario, d.settings, x0[:1], x_hat0[:1], Theta0[:1])
    assert list(batch.diverged) == [False, True]
    assert 0 < batch.diverged_time[1] < 1 and np.isnan(batch.diverged_time[0])
    after = batch.t >= batch.diverged_time[1]  # the first bad state is not recorded
    assert np.all(np.isnan(batch.y[1][after])) and np.all(np.isfinite(batch.y[1][~after]))
    np.testing.assert_array_equal(batch.y[0], alone.y[0])
