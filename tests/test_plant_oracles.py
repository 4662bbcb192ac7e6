"""Each plant's F(x), G(x) of (10), written once (`Plant.drift_and_gain`), against an
oracle independent of that code.

- The arms (64), horizontal and vertical: M(q), the Coriolis/centrifugal vector and g(q)
  derived with sympy from the Lagrangian of the geometry in it2exp/plants/robot2dof.py's
  module docstring (link 1's centre of mass at l_c1 (cos q_1, sin q_1), the load's at l_ce
  from joint 2 at the angle q_1 + q_2 − δ_e, inertias I_1, I_e), then F = −M⁻¹(C q̇ + g),
  G = M⁻¹ at random states and random parameters; and the Slotine–Li regressor
  Y(q, q̇, q̇_r, q̈_r) a = M q̈_r + C q̇_r + g with C from M's Christoffel symbols.
- The inverted pendulum: sympy's Euler–Lagrange equations of the cart and the pole (a
  uniform rod of half-length l), the cart's acceleration eliminated.
- The belt and mass: sympy's Euler–Lagrange equations with Rayleigh's dissipation function
  of the two bodies its module docstring describes.
- examples/my_study's Duffing oscillator (a user's plant): its power balance
  E(T) − E(0) = ∫ (−δ ṗ² + ṗ G(p) u) dt along scipy's solve_ivp at tight tolerance.

tests/test_plants.py holds the checks these do not repeat: the arm's kinetic energy from its
centre-of-mass velocities, Ṁ − 2C skew, the public gravity_vector = ∂P/∂q by finite
differences, energy conservation under RK4 for the arms, the pendulum and the undamped
belt, and the belt's pointwise power balance dE/dt = u_1 v + u_2 (ṗ − v) − b_b v² − b_c (v − ṗ)².
"""
import importlib.util
import types
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from it2exp.plants import make_plant

REPO = Path(__file__).resolve().parents[1]
N_STATES = 40


@pytest.fixture
def rng():
    """Each test its own stream, so a test's draws do not depend on which tests ran before."""
    return np.random.default_rng(20261218)


def numeric(expr, symbols):
    """A numpy function of `symbols` that returns the sympy Matrix `expr` (r, c) as an array
    (..., r, c), each entry broadcast to the batch shape of the arguments (a scalar: (..., 1, 1))."""
    matrix = expr if isinstance(expr, sp.MatrixBase) else sp.Matrix([[expr]])
    entries = [[sp.lambdify(symbols, e, modules="numpy") for e in row] for row in matrix.tolist()]

    def fn(*values):
        shape = np.broadcast_shapes(*(np.shape(v) for v in values))
        return np.stack([np.stack([np.broadcast_to(f(*values), shape) for f in row], -1) for row in entries], -2)

    return fn


def euler_lagrange(T, V, q, dq, D=0):
    """(M, b) of M(q) q̈ + b(q, q̇) = Q from the Lagrangian T − V and Rayleigh's D:
    d/dt ∂T/∂q̇ − ∂T/∂q + ∂V/∂q + ∂D/∂q̇ = Q, with d/dt ∂T/∂q̇ = M q̈ + (∂(∂T/∂q̇)/∂q) q̇."""
    momentum = sp.Matrix([T]).jacobian(dq).T
    M = momentum.jacobian(dq)
    b = momentum.jacobian(q) * dq - sp.Matrix([T]).jacobian(q).T + sp.Matrix([V]).jacobian(q).T \
        + sp.Matrix([D]).jacobian(dq).T
    return M, b


# ----- the arms (64) ------------------------------------------------------------------
ARM = sp.symbols("q1 dq1 q2 dq2")
ARM_PARAMS = sp.symbols("m1 me l1 lc1 lce I1 Ie delta_e g")
ARM_ACCEL = sp.symbols("vr1 vr2 ar1 ar2")


def arm_lagrangian():
    """T, V of the arm's geometry (module docstring of it2exp/plants/robot2dof.py), heights
    along +y (the vertical arm's gravity is −g along y)."""
    q1, dq1, q2, dq2 = ARM
    m1, me, l1, lc1, lce, I1, Ie, delta_e, g = ARM_PARAMS
    q, dq = sp.Matrix([q1, q2]), sp.Matrix([dq1, dq2])
    link1 = lc1 * sp.Matrix([sp.cos(q1), sp.sin(q1)])
    load = l1 * sp.Matrix([sp.cos(q1), sp.sin(q1)]) + lce * sp.Matrix([sp.cos(q1 + q2 - delta_e), sp.sin(q1 + q2 - delta_e)])
    v1, ve = link1.jacobian(q) * dq, load.jacobian(q) * dq
    T = (m1 * v1.dot(v1) + I1 * dq1**2 + me * ve.dot(ve) + Ie * (dq1 + dq2) ** 2) / 2
    V = g * (m1 * link1[1] + me * load[1])
    return T, V, q, dq


@pytest.fixture(scope="module")
def arm_model():
    """M, the Coriolis/centrifugal-plus-gravity vector b = C q̇ + g, g(q), and C(q, q̇) from
    the Christoffel symbols of M (the C with Ṁ − 2C skew that Slotine–Li's regressor uses)."""
    T, V, q, dq = arm_lagrangian()
    M, b = euler_lagrange(T, V, q, dq)
    gravity = sp.Matrix([V]).jacobian(q).T
    C = sp.Matrix(2, 2, lambda k, j: sum(
        (sp.diff(M[k, j], q[i]) + sp.diff(M[k, i], q[j]) - sp.diff(M[i, j], q[k])) / 2 * dq[i] for i in range(2)))
    return types.SimpleNamespace(M=M, b=b, gravity=gravity, C=C)


def random_arm_params(rng, vertical: bool, n: int) -> dict:
    """Per-run parameters (arrays (n,)) away from the defaults, so no default hides an error."""
    p = {name: rng.uniform(0.2, 2.5, n) for name in ("m1", "me", "l1", "lc1", "lce")}
    p.update(I1=rng.uniform(0.05, 0.5, n), Ie=rng.uniform(0.05, 0.5, n), delta_e=rng.uniform(-np.pi, np.pi, n))
    if vertical:
        p["g"] = rng.uniform(5.0, 15.0, n)
    return p


def random_arm_states(rng, n):
    return np.stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n),
                     rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n)], axis=-1)


def arm_values(x, p):
    """The arguments of a `numeric` function of ARM + ARM_PARAMS (g = 0 for the horizontal arm)."""
    return [x[:, 0], x[:, 1], x[:, 2], x[:, 3]] + [p[s.name] if s.name in p else np.zeros(len(x)) for s in ARM_PARAMS]


@pytest.mark.parametrize("name", ["robot2dof", "robot2dof_vertical"])
def test_arm_drift_and_gain_are_the_lagrangian_dynamics(arm_model, name, rng):
    """F = −M⁻¹(C q̇ + g) (the eq64 sign) and G = M⁻¹ from sympy's M and b = C q̇ + g, to 1e-12
    (measured ≈ 1e-15 relative)."""
    vertical = name == "robot2dof_vertical"
    p, x = random_arm_params(rng, vertical, N_STATES), random_arm_states(rng, N_STATES)
    plant = make_plant(name, **p)
    values = arm_values(x, p)
    M = numeric(arm_model.M, ARM + ARM_PARAMS)(*values)
    b = numeric(arm_model.b, ARM + ARM_PARAMS)(*values)[..., 0]
    G = np.linalg.inv(M)
    F = -np.einsum("nij,nj->ni", G, b)
    np.testing.assert_allclose(plant.input_gain(x), G, rtol=1e-12, atol=1e-12 * np.abs(G).max())
    np.testing.assert_allclose(plant.drift(x), F, rtol=1e-12, atol=1e-12 * np.abs(F).max())


def regressor_parameters(k, vertical: bool) -> np.ndarray:
    """a = (a_1 … a_4) of (64), and for the vertical arm (g_1, g_2 cos δ_e, g_2 sin δ_e) with
    g(q) = (g_1 cos q_1 + g_2 cos(q_12 − δ_e), g_2 cos(q_12 − δ_e)): the columns of `regressor`."""
    a = [k.a1, k.a2, k.a3, k.a4]
    if vertical:
        a += [k.g1, k.g2 * np.cos(k.delta_e), k.g2 * np.sin(k.delta_e)]
    return np.array(a)


@pytest.mark.parametrize("name", ["robot2dof", "robot2dof_vertical"])
def test_arm_regressor_is_the_lagrangian_dynamics(arm_model, name, rng):
    """Y(q, q̇, q̇_r, q̈_r) a = M q̈_r + C(q, q̇) q̇_r (+ g) at random states, references and
    parameters, with sympy's M, Christoffel C and g."""
    vertical = name == "robot2dof_vertical"
    expr = arm_model.M * sp.Matrix(ARM_ACCEL[2:]) + arm_model.C * sp.Matrix(ARM_ACCEL[:2])
    if vertical:
        expr += arm_model.gravity
    torque = numeric(expr, ARM + ARM_PARAMS + ARM_ACCEL)
    for _ in range(N_STATES):
        p = {key: value[0] for key, value in random_arm_params(rng, vertical, 1).items()}
        plant = make_plant(name, **p)
        x, ref = random_arm_states(rng, 1)[0], rng.uniform(-3.0, 3.0, 4)
        k = types.SimpleNamespace(**plant.kernel_coefficients(types.SimpleNamespace(**plant.params)))
        Y = np.full((2, plant.REGRESSOR_PARAMETERS), np.nan)
        plant.regressor(x, k, *ref, Y)
        a = regressor_parameters(k, vertical)
        assert Y.shape[1] == a.size
        expected = torque(*x, *(p.get(s.name, 0.0) for s in ARM_PARAMS), *ref)[:, 0]
        np.testing.assert_allclose(Y @ a, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


# ----- the inverted pendulum ------------------------------------------------------------
def test_inverted_pendulum_is_the_cart_and_pole_lagrangian(rng):
    """Cart at s (mass m_c, force u), pole a uniform rod of mass m, half-length l (inertia m l²/3
    about its centre) with its centre at (s − l sin θ, l cos θ): θ > 0 leans it against u, the
    sign for which Wang's G = cos θ / ((m_c + m) l (…)) is positive at the upright. θ̈ solved
    from the Euler–Lagrange equations (s̈ eliminated) gives F (u = 0) and G = ∂θ̈/∂u."""
    s, ds, th, dth, u = sp.symbols("s ds theta dtheta u")
    g, mc, m, l = sp.symbols("g mc m l", positive=True)
    q, dq = sp.Matrix([s, th]), sp.Matrix([ds, dth])
    centre = sp.Matrix([s - l * sp.sin(th), l * sp.cos(th)])
    v = centre.jacobian(q) * dq
    T = (mc * ds**2 + m * v.dot(v) + m * l**2 / 3 * dth**2) / 2
    M, b = euler_lagrange(T, g * m * centre[1], q, dq)
    theta_ddot = M.LUsolve(sp.Matrix([u, 0]) - b)[1]
    drift, gain = theta_ddot.subs(u, 0), sp.diff(theta_ddot, u)

    n = N_STATES
    p = dict(g=rng.uniform(5.0, 15.0, n), mc=rng.uniform(0.2, 3.0, n), m=rng.uniform(0.05, 1.0, n), l=rng.uniform(0.2, 1.5, n))
    x = np.stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-4.0, 4.0, n)], axis=-1)
    # the cart's speed cancels from θ̈ (not simplified here): any value must do
    values = [rng.uniform(-3.0, 3.0, n), x[:, 1], x[:, 0], p["g"], p["mc"], p["m"], p["l"]]
    symbols = (ds, dth, th, g, mc, m, l)
    plant = make_plant("inverted_pendulum", **p)
    np.testing.assert_allclose(plant.drift(x), numeric(drift, symbols)(*values)[..., 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.input_gain(x), numeric(gain, symbols)(*values), rtol=1e-12, atol=1e-13)


# ----- the belt and mass ----------------------------------------------------------------
def test_belt_mass_is_the_lagrangian_with_rayleigh_dissipation(rng):
    """Belt at s (v = ṡ, mass m_b, drag b_b), mass at p (m_s, spring k p + k_3 p³), the viscous
    coupling b_c (v − ṗ) in Rayleigh's D = ½ b_b ṡ² + ½ b_c (ṡ − ṗ)²; u_1 pushes the belt and
    u_2, mounted on the belt, pushes the mass: virtual work u_1 δs + u_2 (δp − δs)."""
    s, v, pos, vel, u1, u2 = sp.symbols("s v p pdot u1 u2")
    m_b, b_b, b_c, m_s, k, k3 = sp.symbols("m_b b_b b_c m_s k k3", positive=True)
    q, dq = sp.Matrix([s, pos]), sp.Matrix([v, vel])
    T = (m_b * v**2 + m_s * vel**2) / 2
    V = k * pos**2 / 2 + k3 * pos**4 / 4
    D = (b_b * v**2 + b_c * (v - vel) ** 2) / 2
    M, b = euler_lagrange(T, V, q, dq, D)
    accel = M.LUsolve(sp.Matrix([u1 - u2, u2]) - b)  # (v̇, p̈) = the outputs' r_i-th derivatives
    drift = accel.subs({u1: 0, u2: 0})
    gain = accel.jacobian([u1, u2])

    n = N_STATES
    p = dict(m_b=rng.uniform(0.5, 3.0, n), b_b=rng.uniform(0.0, 2.0, n), b_c=rng.uniform(0.0, 2.0, n),
             m_s=rng.uniform(0.5, 3.0, n), k=rng.uniform(0.5, 6.0, n), k3=rng.uniform(0.0, 3.0, n))
    x = rng.uniform(-2.0, 2.0, (n, 3))
    symbols = (v, pos, vel, m_b, b_b, b_c, m_s, k, k3)
    values = [x[:, 0], x[:, 1], x[:, 2]] + [p[str(sym)] for sym in symbols[3:]]
    plant = make_plant("belt_mass", **p)
    expected_F = numeric(drift, symbols)(*values)[..., 0]
    np.testing.assert_allclose(plant.drift(x), expected_F, rtol=1e-12, atol=1e-12 * np.abs(expected_F).max())
    np.testing.assert_allclose(plant.input_gain(x), numeric(gain, symbols)(*values), rtol=1e-12, atol=1e-15)


# ----- a user's plant: examples/my_study's Duffing oscillator -----------------------------
def duffing_class():
    spec = importlib.util.spec_from_file_location("my_study_duffing", REPO / "examples" / "my_study" / "duffing.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.Duffing


@pytest.mark.parametrize("damped_and_driven", [False, True], ids=["conservative", "damped_driven"])
def test_duffing_power_balance_along_solve_ivp(damped_and_driven, rng):
    """E = ½ ṗ² + ½ α p² + ¼ β p⁴ (duffing.py's docstring) changes by the work of the damping
    and of the input, ∫ (−δ ṗ² + ṗ b (1 + 0.3 cos p) u) dt, integrated alongside the state
    by DOP853 at rtol 1e-12 (u = 0 and δ = 0: E is conserved, the docstring's statement)."""
    delta, u = (0.3, lambda t: 0.8 * np.sin(1.3 * t)) if damped_and_driven else (0.0, lambda t: 0.0)
    plant = duffing_class()(delta=delta, alpha=rng.uniform(0.5, 2.0), beta=rng.uniform(0.2, 1.5), b=rng.uniform(0.5, 2.0))
    p = plant.params

    def energy(x):
        return 0.5 * x[1] ** 2 + 0.5 * p["alpha"] * x[0] ** 2 + 0.25 * p["beta"] * x[0] ** 4

    def augmented(t, z):  # the state, then the work of the damping and of the input
        x, force = z[:2], u(t)
        damping, drive = -p["delta"] * x[1] ** 2, x[1] * p["b"] * (1.0 + 0.3 * np.cos(x[0])) * force
        return np.concatenate([plant.rhs(x, [force]), [damping, drive]])

    x0 = np.array([1.2, -0.4])
    sol = solve_ivp(augmented, (0.0, 20.0), np.append(x0, [0.0, 0.0]), method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    x1, works = sol.y[:2, -1], sol.y[2:, -1]
    np.testing.assert_allclose(energy(x1) - energy(x0), works.sum(), atol=1e-10 * energy(x0))  # measured ≤ 8e-12
    assert np.abs(x1 - x0).max() > 0.1  # the oscillator moved
    if damped_and_driven:  # and neither work is negligible: the balance is not 0 = 0
        assert np.all(np.abs(works) > 0.1 * energy(x0))
