"""Plants of the class (1)/(10): structure, the manipulator's mechanics, batching, validation.

Oracles: hand-written block matrices of (10), the arm's geometry (centre-of-mass
velocities and heights written out here), conservation of energy under a fixed-step
RK4 written here, power balances, and per-run loops.
"""

import numpy as np
import pytest

from it2exp.plants import PLANTS, Plant, canonical_form, make_plant
from it2exp.plants.base import inverse_2x2

RNG = np.random.default_rng(20240601)


def rk4(f, x, dt, steps):
    """Classic fixed-step RK4 (the test's own integrator)."""
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def random_arm_states(n):
    q = RNG.uniform(-np.pi, np.pi, (n, 2))
    dq = RNG.uniform(-2.0, 2.0, (n, 2))
    return np.stack([q[:, 0], dq[:, 0], q[:, 1], dq[:, 1]], axis=-1)


def random_states(plant, n):
    return RNG.uniform(-1.2, 1.2, (n, plant.n))


# ----- canonical form (10)-(11) ---------------------------------------------------------
def test_canonical_form_r12_by_hand():
    a, b, c = canonical_form((1, 2))
    np.testing.assert_array_equal(a, [[0, 0, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(b, [[1, 0], [0, 0], [0, 1]])
    np.testing.assert_array_equal(c, [[1, 0], [0, 1], [0, 0]])


def test_canonical_form_r3_by_hand():
    a, b, c = canonical_form((3,))
    np.testing.assert_array_equal(a, [[0, 1, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(b, [[0], [0], [1]])
    np.testing.assert_array_equal(c, [[1], [0], [0]])


def test_canonical_form_r22_by_hand():
    a, b, c = canonical_form((2, 2))
    np.testing.assert_array_equal(a, [[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]])
    np.testing.assert_array_equal(b, [[0, 0], [1, 0], [0, 0], [0, 1]])
    np.testing.assert_array_equal(c, [[1, 0], [0, 0], [0, 1], [0, 0]])


@pytest.mark.parametrize("bad", [(), (0, 2), (2.0,), (-1,)])
def test_canonical_form_rejects_bad_degrees(bad):
    with pytest.raises(ValueError, match="relative_degrees"):
        canonical_form(bad)


# ----- the manipulator (64)-(66) ------------------------------------------------------
def test_mass_matrix_symmetric_positive_definite_on_q2_grid():
    arm = make_plant("robot2dof")
    q2 = np.linspace(-np.pi, np.pi, 721)
    x = np.stack([np.zeros_like(q2), np.zeros_like(q2), q2, np.zeros_like(q2)], axis=-1)
    m = arm.mass_matrix(x)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    assert np.linalg.eigvalsh(m).min() > 0.0


def test_mass_matrix_matches_the_kinetic_energy_of_the_geometry():
    """½ q̇ᵀ M q̇ equals ½ Σ (m |v_com|² + I ω²) with centre-of-mass velocities written out here."""
    arm = make_plant("robot2dof")
    p = arm.params
    x = random_arm_states(50)
    q1, dq1, q2, dq2 = x.T
    v1 = p["lc1"] * dq1 * np.stack([-np.sin(q1), np.cos(q1)])
    angle = q1 + q2 - p["delta_e"]
    ve = p["l1"] * dq1 * np.stack([-np.sin(q1), np.cos(q1)]) + p["lce"] * (dq1 + dq2) * np.stack([-np.sin(angle), np.cos(angle)])
    ke = 0.5 * (p["m1"] * (v1**2).sum(0) + p["I1"] * dq1**2 + p["me"] * (ve**2).sum(0) + p["Ie"] * (dq1 + dq2) ** 2)
    np.testing.assert_allclose(arm.kinetic_energy(x), ke, rtol=1e-13, atol=1e-13)


def test_mdot_minus_2c_is_skew_symmetric():
    """Ṁ by a central difference of M along q̇ (ε = 1e-6, error ~1e-12)."""
    arm = make_plant("robot2dof")
    x = random_arm_states(40)
    dq = x[:, [1, 3]]
    step = np.zeros_like(x)
    eps = 1e-6
    step[:, [0, 2]] = eps * dq
    mdot = (arm.mass_matrix(x + step) - arm.mass_matrix(x - step)) / (2 * eps)
    n = mdot - 2 * arm.coriolis_matrix(x)
    np.testing.assert_allclose(n + np.swapaxes(n, -1, -2), 0.0, atol=1e-8)
    assert np.abs(n).max() > 0.1  # the check is not vacuous


def test_coriolis_matrix_is_the_printed_one():
    arm = make_plant("robot2dof")
    p = arm.params
    x = np.array([0.3, 0.7, -1.1, 0.4])
    a3 = p["me"] * p["l1"] * p["lce"] * np.cos(p["delta_e"])
    a4 = p["me"] * p["l1"] * p["lce"] * np.sin(p["delta_e"])
    h = a3 * np.sin(-1.1) - a4 * np.cos(-1.1)
    np.testing.assert_allclose(arm.coriolis_matrix(x), [[-h * 0.4, -h * 1.1], [h * 0.7, 0.0]], rtol=1e-15)


def test_inverse_2x2_matches_linalg_inv():
    mats = RNG.normal(size=(30, 2, 2)) + 3 * np.eye(2)
    np.testing.assert_allclose(inverse_2x2(mats), np.linalg.inv(mats), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", ["robot2dof", "robot2dof_vertical"])
def test_arm_satisfies_lagrange_equation(name):
    """M q̈ + C q̇ + g(q) − u = 0 for the accelerations rhs returns (G = M⁻¹, F = −M⁻¹(C q̇ + g))."""
    arm = make_plant(name)
    x, u = random_arm_states(25), RNG.normal(size=(25, 2))
    qdd = arm.rhs(x, u)[:, [1, 3]]
    gravity = arm.gravity_vector(x) if name == "robot2dof_vertical" else 0.0
    residual = np.einsum("nij,nj->ni", arm.mass_matrix(x), qdd) + np.einsum("nij,nj->ni", arm.coriolis_matrix(x), x[:, [1, 3]]) + gravity - u
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,njk->nik", arm.input_gain(x), arm.mass_matrix(x)), np.broadcast_to(np.eye(2), (25, 2, 2)), atol=1e-13)


@pytest.mark.slow
def test_kinetic_energy_conserved_by_rk4_horizontal_arm():
    """u = 0, 10 s at dt = 1e-3 with RK4: measured relative drift ≈ 1.5e-11 (bound 1e-6)."""
    arm = make_plant("robot2dof")
    x0 = random_arm_states(6)
    x0[0] = [1.0, 1.0, 0.5, 0.0]  # the paper's x(0)
    zero = np.zeros((6, 2))
    x1 = rk4(lambda x: arm.rhs(x, zero), x0, 1e-3, 10_000)
    drift = np.abs(arm.kinetic_energy(x1) / arm.kinetic_energy(x0) - 1).max()
    assert drift < 1e-6, f"relative kinetic-energy drift {drift:.2e} (measured ≈ 1.5e-11)"
    assert np.abs(x1 - x0).max() > 0.5  # the arm actually moved


@pytest.mark.slow
def test_total_energy_conserved_by_rk4_vertical_arm():
    """u = 0, 10 s at dt = 1e-3: drift of KE + P relative to the energy scale KE(0) + |P(0)| + 1 J measured ≈ 2.1e-8 (bound 1e-6)."""
    arm = make_plant("robot2dof_vertical")
    x0 = random_arm_states(6)
    x0[0] = [1.0, 1.0, 0.5, 0.0]
    zero = np.zeros((6, 2))
    x1 = rk4(lambda x: arm.rhs(x, zero), x0, 1e-3, 10_000)
    scale = arm.kinetic_energy(x0) + np.abs(arm.potential_energy(x0)) + 1.0
    drift = (np.abs(arm.total_energy(x1) - arm.total_energy(x0)) / scale).max()
    assert drift < 1e-6, f"relative total-energy drift {drift:.2e} (measured ≈ 2.1e-8)"
    assert np.abs(x1 - x0).max() > 0.5


def test_vertical_potential_is_the_geometry_and_its_gradient_is_gravity():
    arm = make_plant("robot2dof_vertical")
    p = arm.params
    x = random_arm_states(30)
    q1, q2 = x[:, 0], x[:, 2]
    heights = p["m1"] * p["lc1"] * np.sin(q1) + p["me"] * (p["l1"] * np.sin(q1) + p["lce"] * np.sin(q1 + q2 - p["delta_e"]))
    np.testing.assert_allclose(arm.potential_energy(x), p["g"] * heights, rtol=1e-14, atol=1e-13)
    eps = 1e-6
    grad = []
    for k in (0, 2):
        e = np.zeros(4)
        e[k] = eps
        grad.append((arm.potential_energy(x + e) - arm.potential_energy(x - e)) / (2 * eps))
    np.testing.assert_allclose(arm.gravity_vector(x), np.stack(grad, -1), atol=1e-7)


def test_vertical_arm_without_gravity_is_the_horizontal_arm():
    x, u = random_arm_states(10), RNG.normal(size=(10, 2))
    np.testing.assert_allclose(make_plant("robot2dof_vertical", g=0.0).rhs(x, u), make_plant("robot2dof").rhs(x, u), rtol=1e-15, atol=1e-15)


def test_drift_sign_eq65_is_the_opposite_drift():
    x = random_arm_states(20)
    f64, f65 = make_plant("robot2dof").drift(x), make_plant("robot2dof", drift_sign="eq65").drift(x)
    np.testing.assert_allclose(f65, -f64, rtol=1e-15)
    assert np.abs(f64).max() > 0.1
    np.testing.assert_array_equal(make_plant("robot2dof", drift_sign="eq65").input_gain(x), make_plant("robot2dof").input_gain(x))


def test_drift_sign_is_kept_by_with_params_and_checked():
    arm = make_plant("robot2dof", drift_sign="eq65").with_params(me=3.0)
    assert arm.drift_sign == "eq65" and arm.params["me"] == 3.0
    with pytest.raises(ValueError, match="robot2dof.*drift_sign"):
        make_plant("robot2dof", drift_sign="65")
    with pytest.raises(ValueError, match="robot2dof_vertical.*drift_sign"):
        make_plant("robot2dof_vertical", drift_sign="eq65")


# ----- the other plants -------------------------------------------------------------
def pendulum_energy(p, x):
    theta, omega = x[..., 0], x[..., 1]
    inertia = p["m"] * p["l"] ** 2 * (4 / 3 - p["m"] * np.cos(theta) ** 2 / (p["mc"] + p["m"]))
    return 0.5 * inertia * omega**2 + p["m"] * p["g"] * p["l"] * np.cos(theta)


def test_inverted_pendulum_energy_conserved_by_rk4():
    """u = 0, 5 s at dt = 2e-3 (three large swings): measured relative drift ≈ 5.4e-11."""
    pend = make_plant("inverted_pendulum")
    x0 = np.array([[0.2, 0.0], [2.5, -1.0], [-1.0, 3.0]])
    x1 = rk4(lambda x: pend.rhs(x, np.zeros((3, 1))), x0, 2e-3, 2_500)
    e0 = pendulum_energy(pend.params, x0)
    drift = np.abs(pendulum_energy(pend.params, x1) - e0).max() / np.abs(e0).max()
    assert drift < 1e-6, f"relative energy drift {drift:.2e} (measured ≈ 5.4e-11)"


def test_inverted_pendulum_wang_values_at_upright():
    """At x = 0: ∂f/∂x_1 = g / (l (4/3 − m/(m_c+m))) and G = 1 / ((m_c+m) l (4/3 − m/(m_c+m)))."""
    pend = make_plant("inverted_pendulum")
    denom = 0.5 * (4 / 3 - 0.1 / 1.1)
    np.testing.assert_allclose(pend.input_gain(np.zeros(2)), [[1 / (1.1 * denom)]], rtol=1e-14)
    eps = 1e-7
    slope = (pend.drift(np.array([eps, 0.0])) - pend.drift(np.array([-eps, 0.0]))) / (2 * eps)
    np.testing.assert_allclose(slope, [9.8 / denom], rtol=1e-8)


def belt_mass_energy(p, x):
    v, pos, vel = x[..., 0], x[..., 1], x[..., 2]
    return 0.5 * p["m_b"] * v**2 + 0.5 * p["m_s"] * vel**2 + 0.5 * p["k"] * pos**2 + 0.25 * p["k3"] * pos**4


def test_belt_mass_power_balance():
    """dE/dt = u_1 v + u_2 (ṗ − v) − b_b v² − b_c (v − ṗ)², with ∇E written out here."""
    plant = make_plant("belt_mass")
    p = plant.params
    x, u = random_states(plant, 40), RNG.normal(size=(40, 2))
    v, pos, vel = x.T
    grad = np.stack([p["m_b"] * v, p["k"] * pos + p["k3"] * pos**3, p["m_s"] * vel], -1)
    de_dt = (grad * plant.rhs(x, u)).sum(-1)
    expected = u[:, 0] * v + u[:, 1] * (vel - v) - p["b_b"] * v**2 - p["b_c"] * (v - vel) ** 2
    np.testing.assert_allclose(de_dt, expected, rtol=1e-12, atol=1e-12)


def test_belt_mass_conserves_energy_without_damping():
    """b_b = b_c = 0, 5 s at dt = 2e-3: measured relative drift ≈ 1.2e-12."""
    plant = make_plant("belt_mass", b_b=0.0, b_c=0.0)
    x0 = np.array([[0.5, 1.0, -0.3], [-1.0, -2.0, 1.0]])
    x1 = rk4(lambda x: plant.rhs(x, np.zeros((2, 2))), x0, 2e-3, 2_500)
    e0 = belt_mass_energy(plant.params, x0)
    assert np.abs(belt_mass_energy(plant.params, x1) / e0 - 1).max() < 1e-6


# ----- every plant: structure, batching, per-run parameters, validation ------------------
ALL = sorted(PLANTS)


@pytest.mark.parametrize("name", ALL)
def test_rhs_is_the_block_form_of_10(name):
    """ẋ = A x + B (F + G u − d) with (A, B) from canonical_form; y = Cᵀx."""
    plant = make_plant(name)
    a, b, c = canonical_form(plant.relative_degrees)
    x, u, d = random_states(plant, 12), RNG.normal(size=(12, plant.m)), RNG.normal(size=(12, plant.m))
    accel = plant.drift(x) + np.einsum("nij,nj->ni", plant.input_gain(x), u) - d
    np.testing.assert_allclose(plant.rhs(x, u, disturbance=d), x @ a.T + accel @ b.T, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(plant.output(x), x @ c)
    assert plant.output_indices == tuple(int(k) for k in np.flatnonzero(c.any(axis=1)))


@pytest.mark.parametrize("name", ALL)
def test_delayed_channel_uses_delayed_drift_only(name):
    plant = make_plant(name)
    x, xd, u = random_states(plant, 8), random_states(plant, 8), RNG.normal(size=(8, plant.m))
    channel = plant.m - 1
    got = plant.rhs(x, u, x_delayed=xd, delayed_channels=(channel,))
    a, b, _ = canonical_form(plant.relative_degrees)
    f = plant.drift(x)
    f[:, channel] = plant.drift(xd)[:, channel]
    expected = x @ a.T + (f + np.einsum("nij,nj->ni", plant.input_gain(x), u)) @ b.T
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14)
    assert not np.allclose(got, plant.rhs(x, u))


@pytest.mark.parametrize("name", ALL)
def test_batched_rhs_equals_per_run_loop(name):
    plant = make_plant(name)
    x, u = random_states(plant, 7), RNG.normal(size=(7, plant.m))
    batched = plant.rhs(x, u)
    looped = np.stack([plant.rhs(x[k], u[k]) for k in range(7)])
    np.testing.assert_array_equal(batched.shape, (7, plant.n))
    np.testing.assert_allclose(batched, looped, rtol=1e-15, atol=1e-15)
    extra = plant.rhs(x.reshape(7, 1, plant.n).repeat(3, 1), u.reshape(7, 1, plant.m).repeat(3, 1))
    np.testing.assert_allclose(extra, batched[:, None, :].repeat(3, 1), rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("name", ALL)
def test_per_run_parameter_arrays_equal_per_run_plants(name):
    plant = make_plant(name)
    n_runs = 5
    scales = np.linspace(0.7, 1.3, n_runs)
    overrides = {k: v * scales for k, v in plant.params.items()}
    batch = plant.with_params(**overrides)
    x, u = random_states(plant, n_runs), RNG.normal(size=(n_runs, plant.m))
    looped = np.stack([plant.with_params(**{k: float(v[r]) for k, v in overrides.items()}).rhs(x[r], u[r]) for r in range(n_runs)])
    np.testing.assert_allclose(batch.rhs(x, u), looped, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(batch.rhs(x[:1], u[:1]), np.stack([batch.with_params(**{k: float(v[r]) for k, v in overrides.items()}).rhs(x[0], u[0]) for r in range(n_runs)]), rtol=1e-13, atol=1e-13)
    deeper = batch.rhs(x[:, None, :].repeat(2, 1), u[:, None, :].repeat(2, 1))
    np.testing.assert_allclose(deeper, looped[:, None, :].repeat(2, 1), rtol=1e-13, atol=1e-13)
    assert batch.input_gain(x).shape == (n_runs, plant.m, plant.m)


@pytest.mark.parametrize("name", ALL)
def test_unchecked_model_is_the_checked_one_and_lets_non_finite_states_through(name):
    """The nominal model's hot-loop forms (F₀₁ = F, G₀ = G): drift and input_gain on finite
    states, per-run parameters included; a non-finite state (a diverging run's stage) gives
    a non-finite drift where the checked forms refuse it, and leaves the other runs alone."""
    plant = make_plant(name)
    batch = plant.with_params(**{k: v * np.linspace(0.7, 1.3, 5) for k, v in plant.params.items()})
    x = random_states(plant, 5)
    for model in (plant, batch):
        assert np.array_equal(model.drift_unchecked(x), model.drift(x))
        assert np.array_equal(model.input_gain_unchecked(x), model.input_gain(x))
    bad = x.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        plant.drift(bad)
    drift, gain = batch.drift_unchecked(bad), batch.input_gain_unchecked(bad)
    assert np.isnan(drift[2]).any()  # (G of the belt-mass plant does not depend on x)
    finite = [0, 1, 3, 4]  # the other runs' values are untouched
    assert np.array_equal(drift[finite], batch.drift(x)[finite]) and np.array_equal(gain[finite], batch.input_gain(x)[finite])


@pytest.mark.parametrize("name", ALL)
def test_names_units_and_shapes(name):
    plant = make_plant(name)
    assert plant.name == name
    assert plant.n == sum(plant.relative_degrees) == len(plant.state_names) == len(plant.state_units)
    assert plant.m == len(plant.output_names) == len(plant.input_names) == len(plant.output_units) == len(plant.input_units)
    assert [plant.state_names[k] for k in plant.output_indices] == list(plant.output_names)
    assert plant.drift(np.zeros((3, plant.n))).shape == (3, plant.m)
    assert plant.input_gain(np.zeros((3, plant.n))).shape == (3, plant.m, plant.m)


@pytest.mark.parametrize("name", ALL)
def test_bad_inputs_raise_naming_plant_and_field(name):
    plant = make_plant(name)
    x, u = np.zeros((4, plant.n)), np.zeros((4, plant.m))
    first = next(iter(plant.params))
    cases = [
        (lambda: make_plant(name, no_such_param=1.0), "no_such_param"),
        (lambda: plant.with_params(no_such_param=1.0), "no_such_param"),
        (lambda: plant.with_params(**{first: np.nan}), first),
        (lambda: plant.with_params(**{first: np.ones((2, 2))}), first),
        (lambda: plant.with_params(**{first: "heavy"}), first),
        (lambda: plant.rhs(np.zeros((4, plant.n + 1)), u), "x"),
        (lambda: plant.rhs(np.full((4, plant.n), np.nan), u), "x"),
        (lambda: plant.rhs(x, np.zeros((4, plant.m + 1))), "actuator"),
        (lambda: plant.rhs(x, np.full((4, plant.m), np.inf)), "actuator"),
        (lambda: plant.rhs(x, np.zeros((3, plant.m))), "actuator"),
        (lambda: plant.rhs(x, u, disturbance=np.full((4, plant.m), np.nan)), "disturbance"),
        (lambda: plant.rhs(x, u, delayed_channels=(0,)), "x_delayed"),
        (lambda: plant.rhs(x, u, x_delayed=x, delayed_channels=(plant.m,)), "delayed_channels"),
        (lambda: plant.rhs(x, u, x_delayed=x[:2], delayed_channels=(0,)), "x_delayed"),
        (lambda: plant.drift(np.zeros(plant.n + 2)), "x"),
        (lambda: plant.with_params(**{first: np.ones(3)}).rhs(x, u), "x"),
    ]
    for call, field in cases:
        with pytest.raises(ValueError, match=rf"{name}.*{field}"):
            call()


@pytest.mark.parametrize("name", ALL)
def test_positive_parameters_are_checked(name):
    plant = make_plant(name)
    for key in plant.POSITIVE:
        with pytest.raises(ValueError, match=rf"{name}.*{key}.*> 0"):
            plant.with_params(**{key: np.array([1.0, -1.0])})


def test_mixed_parameter_array_lengths_rejected():
    with pytest.raises(ValueError, match="robot2dof.*params.*length"):
        make_plant("robot2dof", m1=np.ones(3), me=np.ones(4))


def test_make_plant_unknown_name():
    with pytest.raises(ValueError, match="plant name 'robot3dof'.*robot2dof"):
        make_plant("robot3dof")


def test_with_params_returns_a_new_plant():
    arm = make_plant("robot2dof")
    heavier = arm.with_params(me=np.array([2.0, 3.0]))
    assert arm.params["me"] == 2.0
    assert heavier.params["me"].tolist() == [2.0, 3.0]
    with pytest.raises(ValueError):
        heavier.params["me"][0] = 5.0  # read-only: a plant's parameters cannot change behind its back


class _BrokenPlant(Plant):
    name = "broken"
    relative_degrees = (2,)
    state_names = ("a", "b")
    state_units = ("m", "m/s")
    output_names = ("a",)
    output_units = ("m",)
    input_names = ("u",)
    input_units = ("N",)
    DEFAULTS = {"k": 1.0}

    @staticmethod
    def drift_and_gain(x, k, F, G):
        F[0] = 0.0 * x[0]
        G[0, 0] = k.k


def _writes(F=None, G=None):
    """A drift_and_gain of the broken plant that sets F[0] and G[0, 0] by the given rules."""
    def drift_and_gain(x, k, F_out, G_out):
        F_out[0] = 0.0 * x[0] if F is None else F(x)
        G_out[0, 0] = k.k if G is None else G(x)
    return staticmethod(drift_and_gain)


def _second_output(x, k, F, G):
    F[0], F[1] = 0.0, 0.0  # m = 1: F has one entry
    G[0, 0] = 1.0


def _third_state(x, k, F, G):
    F[0] = x[2]  # n = 2: no x[2]
    G[0, 0] = 1.0


def _unassigned_gain(x, k, F, G):
    F[0] = 0.0


@pytest.mark.parametrize(
    "attrs, field",
    [
        ({"state_names": ("a",)}, "state_names"),
        ({"input_units": ()}, "input_units"),
        ({"relative_degrees": (0, 2)}, "relative_degrees"),
        ({"drift_and_gain": staticmethod(_second_output)}, "drift_and_gain fails .*IndexError"),
        ({"drift_and_gain": staticmethod(_third_state)}, "drift_and_gain fails .*IndexError"),
        ({"drift_and_gain": staticmethod(_unassigned_gain)}, r"drift_and_gain leaves G\[0, 0\]"),
        ({"drift_and_gain": _writes(G=lambda x: np.inf)}, r"drift_and_gain leaves G\[0, 0\] non-finite"),
        ({"drift_and_gain": _writes(F=lambda x: np.nan * x[0])}, r"drift_and_gain leaves F\[0\] non-finite"),
    ],
)
def test_validate_catches_inconsistent_plants(attrs, field):
    broken = type("Broken", (_BrokenPlant,), attrs)
    with pytest.raises(ValueError, match=rf"broken.*{field}"):
        broken()


def test_validate_catches_singular_gain():
    with pytest.raises(ValueError, match="broken.*drift_and_gain.*singular G"):
        _BrokenPlant(k=0.0)
