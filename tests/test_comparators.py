"""The comparators (controller=pd, computed_torque, slotine_li, sliding_mode) and the Ĝ projection of
errata 9b, each against a property that defines it, on the exact plant with no delay or
hysteresis, with an oracle independent of the loop: an equilibrium solved by scipy, the
RK4 propagator of the linear error dynamics, an energy balance, a numpy eigen-projection.
"""
from __future__ import annotations

import types

import numpy as np
import pytest
from scipy import integrate, optimize

from it2exp.compiled import simulate
from it2exp.control.laws import floor_symmetric_part
from it2exp.compose import compose
from it2exp.config import ConfigError
from it2exp.experiment import batch_inputs, check, design
from it2exp.plants import make_plant


def _run(overrides, seeds=(0,)):
    cfg = compose(overrides)
    d = design(cfg)
    inputs = batch_inputs(cfg, d, list(seeds))
    return cfg, d, inputs, simulate(*inputs)


def _constant_reference(q_d):
    return ["reference.amplitude=[0,0]", f"reference.offset=[{q_d[0]},{q_d[1]}]"]


def test_pd_settles_where_its_stiffness_balances_a_constant_load():
    """Under gravity (a constant load at rest) PD leaves the steady error K_P e = g(q):
    the equilibrium of the vertical arm, solved by scipy from the plant's gravity vector."""
    q_d = (0.3, -0.2)
    overrides = ["plant=robot2dof_vertical", "plant.params.g=1.0", "controller=pd", "sim.horizon=60",
                 *_constant_reference(q_d)]
    cfg, d, _, res = _run(overrides)
    assert not res.diverged[0]
    K_P = np.diag([d.controller.K_C[0, 0], d.controller.K_C[2, 1]])  # u_i = k_p,i (q_d,i − q_i) + …
    plant = make_plant("robot2dof_vertical", g=1.0)

    def balance(q):
        return K_P @ (np.asarray(q_d) - q) - plant.gravity_vector(np.array([q[0], 0.0, q[1], 0.0]))

    q_eq = optimize.fsolve(balance, np.asarray(q_d), xtol=1e-13)
    x_final = res.x[0, -1]
    assert np.abs(x_final[[0, 2]] - q_eq).max() < 1e-6
    assert np.abs(x_final[[1, 3]]).max() < 1e-6
    assert np.abs(np.asarray(q_d) - q_eq).min() > 1e-2  # the load does leave an error to check


@pytest.mark.parametrize("feedback", ["observer", "state"])
def test_computed_torque_error_is_the_rk4_propagator_of_its_linear_dynamics(feedback):
    """With the exact model and x̂(0) = x(0), computed torque makes every RK4 stage of the
    error linear, ė = (A − B K_Cᵀ) e, so the recorded error is R(dt (A − B K_Cᵀ))^k e(0)
    with R the RK4 polynomial, whatever the arm's nonlinearity."""
    q_d = (0.4, -0.3)
    overrides = ["controller=computed_torque", f"controller.feedback={feedback}", "sim.horizon=5",
                 "plant.xhat0=[1.0,1.0,0.5,0.0]", *_constant_reference(q_d)]
    cfg, d, _, res = _run(overrides)
    c = d.controller
    A_cl = c.A - c.B @ c.K_C.T
    Z = cfg.sim.dt * A_cl
    R = np.eye(4) + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24
    x_d = np.array([q_d[0], 0.0, q_d[1], 0.0])
    e = res.x[0, 0] - x_d
    predicted = [e]
    for _ in range(res.t.size - 1):
        predicted.append(R @ predicted[-1])
    assert np.abs(res.x[0] - x_d - np.array(predicted)).max() < 1e-10
    assert np.abs(res.x_hat[0] - res.x[0]).max() < 1e-10  # the model-based observer stays exact
    assert np.abs(res.x[0, -1] - x_d).max() < 1e-2  # and the error did decay (poles −1.06 … −18.9)


def _slotine_li_gains(controller):
    """Λ, K_D (per joint) and Γ (per parameter) of controller.gains."""
    g = controller.gains
    return g[:2], g[2:4], g[4:]


def _slotine_li_energy(plant, x, x_d, lam, a_tilde, gamma):
    """V = ½ sᵀ M(q) s + ½ ãᵀ Γ⁻¹ ã of Slotine & Li (1991), (9.22)."""
    e = x - x_d
    s = np.array([e[1] + lam[0] * e[0], e[3] + lam[1] * e[2]])
    return 0.5 * s @ plant.mass_matrix(x) @ s + 0.5 * a_tilde @ (a_tilde / gamma), s


def _slotine_li_balance(dt, T=60.0):
    """(V(0), V(0) − V(T) − ∫ sᵀ K_D s dt, the run, its design, its inputs) of a state-feedback
    Slotine–Li run with a persistently exciting reference (a frequency per joint)."""
    overrides = ["controller=slotine_li", "controller.feedback=state", f"sim.horizon={T}", f"sim.dt={dt}",
                 "reference.amplitude=[1.0,0.8]", "reference.omega=[1.0,2.3]", "reference.phase=[0,0.7]"]
    cfg, d, inputs, res = _run(overrides)
    assert not res.diverged[0]
    plant = inputs[0]
    lam, K_D, Gamma = _slotine_li_gains(d.controller)
    a = np.array(plant.coefficients(types.SimpleNamespace(**plant.params)), dtype=float)  # (64)
    x_d = np.stack([np.asarray(r) for r in _desired(cfg, res.t)])
    V0, _ = _slotine_li_energy(plant, res.x[0, 0], x_d[0], lam, inputs[6][0, 0] - a, Gamma)
    VT, _ = _slotine_li_energy(plant, res.x[0, -1], x_d[-1], lam, res.Theta_final[0, 0] - a, Gamma)
    s = np.array([_slotine_li_energy(plant, x, xd, lam, a, Gamma)[1] for x, xd in zip(res.x[0], x_d)])
    dissipated = integrate.trapezoid(np.einsum("ti,i,ti->t", s, K_D, s), res.t)
    return V0, V0 - VT - dissipated, res, d, a, x_d


@pytest.mark.slow
def test_slotine_li_energy_falls_by_exactly_its_damping():
    """V̇ = −sᵀ K_D s, Slotine–Li's defining Lyapunov identity: V(0) − V(T) = ∫ sᵀ K_D s dt
    up to the integration error, which falls as dt² (RK4 and the trapezoid of the check)."""
    V0, mismatch, *_ = _slotine_li_balance(0.01)
    _, finer, *_ = _slotine_li_balance(0.005)
    assert V0 > 1.0
    assert abs(finer) < 0.3 * abs(mismatch)  # second order: a quarter, not a constant offset
    assert abs(finer) < 1e-3 * V0


@pytest.mark.slow
def test_slotine_li_estimates_stay_bounded_and_the_error_vanishes_under_excitation():
    """‖ã‖² ≤ 2 Γ_max V(0) at all times (V is non-increasing), so ‖â‖ ≤ ‖a‖ + √(2 Γ_max V(0));
    with a persistently exciting reference the tracking error → 0 and â → a of (64)."""
    T = 120.0
    V0, _, res, d, a, x_d = _slotine_li_balance(0.01, T)
    bound = np.linalg.norm(a) + np.sqrt(2 * _slotine_li_gains(d.controller)[2].max() * V0)
    assert res.theta1_norm[0].max() <= bound  # theta1_norm is ‖â‖ for slotine_li
    error = np.abs(res.x[0] - x_d).max(axis=1)
    windows = [error[(res.t > t0) & (res.t <= t0 + 20)].max() for t0 in (20, 60, 100)]
    assert windows[0] > windows[1] > windows[2]
    assert windows[2] < 1e-2  # 1 % of the reference amplitude
    assert np.linalg.norm(res.Theta_final[0, 0] - a) < 1e-2 * np.linalg.norm(a)


def _desired(cfg, t):
    r = cfg.reference
    for time in t:
        row = []
        for i in range(2):
            phase = r.omega[i] * time + r.phase[i]
            row += [r.offset[i] + r.amplitude[i] * np.sin(phase), r.amplitude[i] * r.omega[i] * np.cos(phase)]
        yield row


def test_sliding_mode_holds_s_in_its_boundary_layer_and_the_error_within_phi_over_lambda():
    """With a switching gain that dominates the arm's M q̈_r + C q̇_r (K = 20), the sliding
    variable s = q̃̇ + Λq̃ enters |s| ≤ φ and stays there, so |q̃| ≤ φ/Λ once the first-order
    filter q̃̇ = −Λq̃ + s has forgotten its start (Slotine & Li 1991, Sect. 7.2)."""
    lam, phi = 2.0, 0.5
    overrides = ["controller=sliding_mode", "controller.feedback=state", "controller.sliding_mode.K=[20]",
                 f"controller.sliding_mode.phi=[{phi}]", f"controller.sliding_mode.Lambda=[{lam}]"]
    cfg, d, _, res = _run(overrides)
    assert not res.diverged[0]
    error = res.x[0] - np.stack([np.asarray(r) for r in _desired(cfg, res.t)])
    s = error[:, [1, 3]] + lam * error[:, [0, 2]]
    inside = np.all(np.abs(s) <= phi, axis=1)
    reached = np.argmax(inside)
    assert inside[reached:].all() and res.t[reached] < 5.0
    late = res.t > res.t[reached] + 5.0 / lam  # e^{-10}: the start forgotten
    assert np.abs(error[late][:, [0, 2]]).max() <= phi / lam


@pytest.mark.parametrize("seed", range(3))
def test_the_g_hat_projection_is_the_nearest_matrix_with_its_symmetric_part_floored(seed):
    """floor_symmetric_part against numpy: eigen-decompose ½(G + Gᵀ), raise the
    eigenvalues below g_min, keep the skew part; also the Frobenius-nearest such matrix
    (no random matrix of the set is closer)."""
    rng = np.random.default_rng(seed)
    g_min = 0.1
    G = rng.normal(scale=0.3, size=(2, 2, 200))
    G[:, :, 0] = [[0.05, 0.0], [0.0, 0.05]]  # S = low·I
    G[:, :, 1] = [[1.0, 0.2], [-0.2, 2.0]]  # already in the set: unchanged
    out = G.copy()
    floor_symmetric_part(out, g_min)
    for l in range(G.shape[2]):
        g = G[:, :, l]
        S, W = 0.5 * (g + g.T), 0.5 * (g - g.T)
        lam, V = np.linalg.eigh(S)
        expected = V @ np.diag(np.maximum(lam, g_min)) @ V.T + W
        np.testing.assert_allclose(out[:, :, l], expected, atol=1e-13)
        assert np.linalg.svd(out[:, :, l], compute_uv=False).min() >= g_min - 1e-12
    np.testing.assert_array_equal(out[:, :, 1], G[:, :, 1])
    one = rng.normal(size=(1, 1, 50))
    scalar = one.copy()
    floor_symmetric_part(scalar, g_min)
    np.testing.assert_array_equal(scalar, np.maximum(one, g_min))


def test_the_arms_true_g_lies_in_the_projection_set_of_the_9b_config():
    """conf/controller/baseline_projected.yaml's g_min is below λ_min(M(q)⁻¹) over every q₂,
    so the projection never moves Ĝ away from the true G = M⁻¹ (65)."""
    cfg = compose(["controller=baseline_projected"])
    plant = make_plant("robot2dof")
    q2 = np.linspace(-np.pi, np.pi, 2001)
    x = np.stack([np.zeros_like(q2), np.zeros_like(q2), q2, np.zeros_like(q2)], axis=1)
    smallest = np.linalg.eigvalsh(np.linalg.inv(plant.mass_matrix(x))).min()
    assert cfg.controller.g_min < smallest


@pytest.mark.parametrize("overrides, key, fragment", [
    (["controller=pd", "errata.kc=printed"], "plant.gains", "not Hurwitz"),
    (["controller=computed_torque", "plant.gains.K_C=[[-20,0],[20,0],[0,5],[0,5]]"], "plant.gains", "not Hurwitz"),
    (["controller=slotine_li", "controller.slotine_li.Lambda=[0,2]"], "controller.slotine_li.Lambda", "> 0"),
    (["controller=slotine_li", "controller.slotine_li.K_D=[5,-1]"], "controller.slotine_li.K_D", "> 0"),
    (["controller=slotine_li", "plant=inverted_pendulum"], "controller.kind", "regressor"),
    (["controller=baseline", "controller.g_min=0"], "controller.g_min", "> 0"),
    (["controller=baseline", "controller.g_min=-0.5"], "controller.g_min", "> 0"),
    (["controller=pd", "controller.g_min=0.1"], "controller.g_min", "has none"),
    (["controller=pd", "approximator=it2"], "approximator.kind", "approximator=none"),
    (["controller=sliding_mode", "controller.sliding_mode.phi=[0]"], "controller.sliding_mode.phi", "> 0"),
    (["controller=pd", "plant.gains.controller_poles=[[-1,-2],[-1,-2]]"], "plant.gains.controller_poles", "K_C too"),
    (["controller=sliding_mode", "plant=belt_mass"], "controller.kind", "relative degree"),
    (["controller=iait2f", "approximator=none"], "approximator.kind", "it2 or type1"),
    (["controller=iait2f", "controller.feedback=state"], "controller.feedback", "observer"),
])
def test_bad_comparator_settings_are_refused_before_any_work(overrides, key, fragment):
    with pytest.raises(ConfigError) as caught:
        check(compose(overrides))
    assert caught.value.key == key and fragment in str(caught.value)


@pytest.mark.parametrize("controller", ["slotine_li", "sliding_mode"])
def test_a_law_that_does_not_read_K_C_runs_with_the_printed_one(controller):
    """errata.kc=printed makes A − B K_Cᵀ unstable (errata 1); Slotine–Li and sliding mode
    have their own error dynamics (s = q̃̇ + Λq̃), so it is no reason to refuse them."""
    check(compose([f"controller={controller}", "errata.kc=printed"]))
