"""Two-link planar manipulators: the paper's horizontal arm (64)–(66) and a vertical variant.

Source of the model: the paper, Sect. 5.1, which takes it from its ref. [24]; the same
parametrisation (a_1 … a_4, h, δ_e) is Slotine & Li, *Applied Nonlinear Control*
(Prentice Hall, 1991), Sect. 9.1 / Example 9.2 (a horizontal arm, no gravity):

    M(q) q̈ + C(q, q̇) q̇ = u,  x = [q_1, q̇_1, q_2, q̇_2],  y = [q_1, q_2].   (64), (66)

    M_11 = a_1 + 2 a_3 cos q_2 + 2 a_4 sin q_2,  M_12 = M_21 = a_2 + a_3 cos q_2 + a_4 sin q_2,
    M_22 = a_2,  h = a_3 sin q_2 − a_4 cos q_2,
    a_1 = I_1 + m_1 l_c1² + I_e + m_e l_ce² + m_e l_1²,  a_2 = I_e + m_e l_ce²,
    a_3 = m_e l_1 l_ce cos δ_e,  a_4 = m_e l_1 l_ce sin δ_e.

Geometry behind these (used for the gravity of the vertical arm): q_1 is the angle
of link 1 from the x axis, q_2 the angle of link 2 relative to link 1. Link 1's
centre of mass is at l_c1 (cos q_1, sin q_1); the load (link 2 with its end effector)
has mass m_e and its centre of mass at distance l_ce from joint 2, at the angle
q_1 + q_2 − δ_e. Its speed² is l_1² q̇_1² + l_ce² (q̇_1 + q̇_2)²
+ 2 l_1 l_ce q̇_1 (q̇_1 + q̇_2) cos(q_2 − δ_e), which, with cos(q_2 − δ_e) =
cos q_2 cos δ_e + sin q_2 sin δ_e, gives exactly the M above.
"""

from __future__ import annotations

import types

import numpy as np

from ..options import DriftSign
from ..plugin import jitable
from .base import Plant, stack_matrix, stack_vector


@jitable
def arm_mass(c2, s2, k):
    """M_11, M_12 = M_21 of (64) at cos q_2, sin q_2 (M_22 = a_2)."""
    return k.a1 + 2.0 * k.a3 * c2 + 2.0 * k.a4 * s2, k.a2 + k.a3 * c2 + k.a4 * s2


@jitable
def arm_h(c2, s2, k):
    """h = a_3 sin q_2 − a_4 cos q_2 of (64)."""
    return k.a3 * s2 - k.a4 * c2


@jitable
def arm_forces(x, k, load1, load2, F, G):
    """F = sign·M⁻¹ (C q̇ + load) and G = M⁻¹ (64)–(65) of the arm with a generalised load
    torque (load1, load2) added to C(q, q̇) q̇ (gravity on the vertical arm)."""
    dq1, q2, dq2 = x[1], x[2], x[3]
    c2, s2 = np.cos(q2), np.sin(q2)
    m11, m12 = arm_mass(c2, s2, k)  # (64): M(q)
    det = m11 * k.a2 - m12 * m12
    g11, g12, g22 = k.a2 / det, -m12 / det, m11 / det  # (65): G = M⁻¹
    h = arm_h(c2, s2, k)
    force0 = -h * dq2 * dq1 - h * (dq1 + dq2) * dq2 + load1  # C(q, q̇) q̇ of (64)
    force1 = h * dq1 * dq1 + load2
    F[0] = k.sign * (g11 * force0 + g12 * force1)  # (64): F = −M⁻¹ (C q̇ + g)
    F[1] = k.sign * (g12 * force0 + g22 * force1)
    G[0, 0] = g11
    G[0, 1] = g12
    G[1, 0] = g12
    G[1, 1] = g22


@jitable
def arm_regressor(x, vr1, vr2, ar1, ar2, Y):
    """Y(q, q̇, q̇_r, q̈_r) with Y a = M(q) q̈_r + C(q, q̇) q̇_r, linear in a = (a_1 … a_4)
    of (64) (Slotine & Li 1991, Example 9.2): Y (2, 4) of the first four columns."""
    dq1, q2, dq2 = x[1], x[2], x[3]
    cos2, sin2 = np.cos(q2), np.sin(q2)
    w = dq2 * vr1 + (dq1 + dq2) * vr2  # −(C q̇_r)₁ / h
    Y[0, 0], Y[0, 1] = ar1, ar2
    Y[0, 2] = 2.0 * cos2 * ar1 + cos2 * ar2 - sin2 * w
    Y[0, 3] = 2.0 * sin2 * ar1 + sin2 * ar2 + cos2 * w
    Y[1, 0], Y[1, 1] = 0.0, ar1 + ar2
    Y[1, 2] = cos2 * ar1 + sin2 * dq1 * vr1
    Y[1, 3] = sin2 * ar1 - cos2 * dq1 * vr1


class Robot2Dof(Plant):
    """The paper's 2-DOF manipulator in a horizontal plane, (64)–(66).

    F(x) = −M⁻¹ C(q, q̇) q̇ as (64) implies; the printed (65) drops the minus sign
    (errata item 3). ``drift_sign="eq64"`` (default) uses (64); ``drift_sign="eq65"``
    runs the printed (65), F = +M⁻¹ C q̇. G(x) = M⁻¹ in both.
    Defaults are the paper's parameters (Sect. 5.1).
    """

    name = "robot2dof"
    relative_degrees = (2, 2)
    state_names = ("q1", "q1_dot", "q2", "q2_dot")
    state_units = ("rad", "rad/s", "rad", "rad/s")
    output_names = ("q1", "q2")
    output_units = ("rad", "rad")
    input_names = ("u1", "u2")
    input_units = ("N m", "N m")
    DEFAULTS = {"m1": 1.0, "me": 2.0, "l1": 1.0, "lc1": 0.5, "lce": 0.6, "I1": 0.12, "Ie": 0.25, "delta_e": np.pi / 6}
    POSITIVE = frozenset({"m1", "me", "l1", "lc1", "lce", "I1", "Ie"})
    DRIFT_SIGNS = {DriftSign.eq64: -1.0, DriftSign.eq65: +1.0}  # the sign of F for each reading
    # M q̈_r + C q̇_r (+ g) = Y(q, q̇, q̇_r, q̈_r) a is linear in a = (a_1 … a_4) (Slotine & Li
    # 1991, Example 9.2), the regressor the slotine_li law reads (`regressor`).
    REGRESSOR_PARAMETERS = 4

    def __init__(self, drift_sign: DriftSign = DriftSign.eq64, **params):
        if drift_sign not in self.DRIFT_SIGNS:
            raise ValueError(f"plant {self.name!r}: drift_sign must be one of {', '.join(self.DRIFT_SIGNS)}, got {drift_sign!r}")
        self.drift_sign = drift_sign
        super().__init__(**params)

    # ----- the definition (it2exp.plugin) ------------------------------------------
    @staticmethod
    def coefficients(p: types.SimpleNamespace):
        """a_1 … a_4 of Sect. 5.1 from the parameters ``p`` (floats or (N,) arrays, as
        `Plant.params` holds them)."""
        a1 = p.I1 + p.m1 * p.lc1**2 + p.Ie + p.me * p.lce**2 + p.me * p.l1**2
        a2 = p.Ie + p.me * p.lce**2
        a3 = p.me * p.l1 * p.lce * np.cos(p.delta_e)
        a4 = p.me * p.l1 * p.lce * np.sin(p.delta_e)
        return a1, a2, a3, a4

    def kernel_coefficients(self, p) -> dict:
        a1, a2, a3, a4 = self.coefficients(p)
        return dict(a1=a1, a2=a2, a3=a3, a4=a4, sign=self.DRIFT_SIGNS[self.drift_sign])

    @staticmethod
    def drift_and_gain(x, k, F, G):
        arm_forces(x, k, 0.0, 0.0, F, G)

    @staticmethod
    def regressor(x, k, vr1, vr2, ar1, ar2, Y):
        arm_regressor(x, vr1, vr2, ar1, ar2, Y)

    # ----- public views ----------------------------------------------------------
    def _mass(self, x, p) -> np.ndarray:
        k = types.SimpleNamespace(**self.kernel_coefficients(p))
        m11, m12 = arm_mass(np.cos(x[..., 2]), np.sin(x[..., 2]), k)
        return stack_matrix([[m11, m12], [m12, k.a2]])

    def _coriolis(self, x, p) -> np.ndarray:
        k = types.SimpleNamespace(**self.kernel_coefficients(p))
        h, dq1, dq2 = arm_h(np.cos(x[..., 2]), np.sin(x[..., 2]), k), x[..., 1], x[..., 3]
        return stack_matrix([[-h * dq2, -h * (dq1 + dq2)], [h * dq1, 0.0]])  # (64)

    def mass_matrix(self, x) -> np.ndarray:
        """M(q), shape (..., 2, 2), of (64)."""
        return self._mass(*self._prepare(x))

    def coriolis_matrix(self, x) -> np.ndarray:
        """C(q, q̇) = [[−h q̇_2, −h(q̇_1 + q̇_2)], [h q̇_1, 0]] of (64), shape (..., 2, 2)."""
        return self._coriolis(*self._prepare(x))

    def kinetic_energy(self, x) -> np.ndarray:
        """½ q̇ᵀ M(q) q̇, shape (...)."""
        x, p = self._prepare(x)
        dq = stack_vector([x[..., 1], x[..., 3]])
        return 0.5 * np.einsum("...i,...i->...", dq, np.einsum("...ij,...j->...i", self._mass(x, p), dq))


class Robot2DofVertical(Robot2Dof):
    """The same arm in a vertical plane (x horizontal, gravity −g along y), not in the paper.

    M q̈ + C q̇ + g(q) = u, so F = −M⁻¹(C q̇ + g(q)), G = M⁻¹. The gravity vector is
    g(q) = ∂P/∂q of the potential energy of the geometry in the module docstring
    (Slotine & Li 1991, Sect. 9.1 parametrisation, heights measured from joint 1):

        P(q) = g [ (m_1 l_c1 + m_e l_1) sin q_1 + m_e l_ce sin(q_1 + q_2 − δ_e) ],
        g_1 = g [ (m_1 l_c1 + m_e l_1) cos q_1 + m_e l_ce cos(q_1 + q_2 − δ_e) ],
        g_2 = g m_e l_ce cos(q_1 + q_2 − δ_e).

    q = 0 is link 1 horizontal. The printed (65) concerns the horizontal arm only, so
    only ``drift_sign="eq64"`` is accepted here.
    """

    name = "robot2dof_vertical"
    DEFAULTS = {**Robot2Dof.DEFAULTS, "g": 9.81}
    REGRESSOR_PARAMETERS = 7  # a_1 … a_4 and g(m_1 l_c1 + m_e l_1), g m_e l_ce cos δ_e, g m_e l_ce sin δ_e
    DRIFT_SIGNS = {DriftSign.eq64: -1.0}

    def kernel_coefficients(self, p) -> dict:
        # g (m_1 l_c1 + m_e l_1), g m_e l_ce and δ_e of g(q)
        return {**super().kernel_coefficients(p), "g1": p.g * (p.m1 * p.lc1 + p.me * p.l1),
                "g2": p.g * p.me * p.lce, "delta_e": p.delta_e}

    @staticmethod
    def gravity(x, k):
        """g(q) = ∂P/∂q (see the class docstring)."""
        load = k.g2 * np.cos(x[0] + x[2] - k.delta_e)
        return k.g1 * np.cos(x[0]) + load, load

    @staticmethod
    def drift_and_gain(x, k, F, G):
        load = k.g2 * np.cos(x[0] + x[2] - k.delta_e)
        arm_forces(x, k, k.g1 * np.cos(x[0]) + load, load, F, G)

    @staticmethod
    def regressor(x, k, vr1, vr2, ar1, ar2, Y):
        """The first four columns of the horizontal arm, then g(q) = (a_5 cos q_1 + a_6 cos q_12
        + a_7 sin q_12, a_6 cos q_12 + a_7 sin q_12) linear in (a_5, a_6, a_7)."""
        arm_regressor(x, vr1, vr2, ar1, ar2, Y)
        cos12, sin12 = np.cos(x[0] + x[2]), np.sin(x[0] + x[2])
        Y[0, 4], Y[0, 5], Y[0, 6] = np.cos(x[0]), cos12, sin12
        Y[1, 4], Y[1, 5], Y[1, 6] = 0.0, cos12, sin12

    def gravity_vector(self, x) -> np.ndarray:
        """g(q) = ∂P/∂q, shape (..., 2)."""
        x, p = self._prepare(x)
        k = types.SimpleNamespace(**self.kernel_coefficients(p))
        return stack_vector(list(self.gravity(np.moveaxis(x, -1, 0), k)))

    def potential_energy(self, x) -> np.ndarray:
        """P(q) (see the class docstring), shape (...)."""
        x, p = self._prepare(x)
        height = (p.m1 * p.lc1 + p.me * p.l1) * np.sin(x[..., 0]) + p.me * p.lce * np.sin(x[..., 0] + x[..., 2] - p.delta_e)
        return p.g * height

    def total_energy(self, x) -> np.ndarray:
        """Kinetic plus potential energy, shape (...)."""
        return self.kinetic_energy(x) + self.potential_energy(x)
