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
from .base import Plant, inverse_2x2, matvec, stack_matrix, stack_vector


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
    # 1991, Example 9.2), the regressor the slotine_li law writes out (loop.slotine_li_law).
    REGRESSOR_PARAMETERS = 4

    def __init__(self, drift_sign: DriftSign = DriftSign.eq64, **params):
        if drift_sign not in self.DRIFT_SIGNS:
            raise ValueError(f"plant {self.name!r}: drift_sign must be one of {', '.join(self.DRIFT_SIGNS)}, got {drift_sign!r}")
        self.drift_sign = drift_sign
        super().__init__(**params)

    # ----- model terms -----------------------------------------------------------
    @staticmethod
    def coefficients(p: types.SimpleNamespace):
        """a_1 … a_4 of Sect. 5.1 from the parameters ``p`` (floats or (N,) arrays, as
        `Plant.params` holds them); also what the engine's kernel is given for the arm."""
        a1 = p.I1 + p.m1 * p.lc1**2 + p.Ie + p.me * p.lce**2 + p.me * p.l1**2
        a2 = p.Ie + p.me * p.lce**2
        a3 = p.me * p.l1 * p.lce * np.cos(p.delta_e)
        a4 = p.me * p.l1 * p.lce * np.sin(p.delta_e)
        return a1, a2, a3, a4

    def _mass(self, x, p) -> np.ndarray:
        a1, a2, a3, a4 = self.coefficients(p)
        cos2, sin2 = np.cos(x[..., 2]), np.sin(x[..., 2])
        m11 = a1 + 2 * a3 * cos2 + 2 * a4 * sin2  # (64): M_11
        m12 = a2 + a3 * cos2 + a4 * sin2  # M_12 = M_21
        return stack_matrix([[m11, m12], [m12, a2]])

    def _h(self, x, p) -> np.ndarray:
        _, _, a3, a4 = self.coefficients(p)
        return a3 * np.sin(x[..., 2]) - a4 * np.cos(x[..., 2])

    def _coriolis(self, x, p) -> np.ndarray:
        h, dq1, dq2 = self._h(x, p), x[..., 1], x[..., 3]
        return stack_matrix([[-h * dq2, -h * (dq1 + dq2)], [h * dq1, 0.0]])  # (64)

    def _drift_force(self, x, p) -> np.ndarray:
        """The velocity-dependent generalised force C(q, q̇) q̇ that F pushes through −M⁻¹."""
        return matvec(self._coriolis(x, p), stack_vector([x[..., 1], x[..., 3]]))

    def _drift_and_gain(self, x, p) -> tuple[np.ndarray, np.ndarray]:
        gain = inverse_2x2(self._mass(x, p))  # (65): G = M⁻¹
        # (64): F = −M⁻¹ C q̇ ; (65) as printed: F = +M⁻¹ C q̇
        return self.DRIFT_SIGNS[self.drift_sign] * matvec(gain, self._drift_force(x, p)), gain

    def _drift(self, x, p) -> np.ndarray:
        return self._drift_and_gain(x, p)[0]

    def _input_gain(self, x, p) -> np.ndarray:
        return inverse_2x2(self._mass(x, p))

    # ----- public views ----------------------------------------------------------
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
        return 0.5 * np.einsum("...i,...i->...", dq, matvec(self._mass(x, p), dq))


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

    def _gravity(self, x, p) -> np.ndarray:
        load = p.g * p.me * p.lce * np.cos(x[..., 0] + x[..., 2] - p.delta_e)
        return stack_vector([p.g * (p.m1 * p.lc1 + p.me * p.l1) * np.cos(x[..., 0]) + load, load])

    def _drift_force(self, x, p) -> np.ndarray:
        return super()._drift_force(x, p) + self._gravity(x, p)

    def gravity_vector(self, x) -> np.ndarray:
        """g(q) = ∂P/∂q, shape (..., 2)."""
        return self._gravity(*self._prepare(x))

    def potential_energy(self, x) -> np.ndarray:
        """P(q) (see the class docstring), shape (...)."""
        x, p = self._prepare(x)
        height = (p.m1 * p.lc1 + p.me * p.l1) * np.sin(x[..., 0]) + p.me * p.lce * np.sin(x[..., 0] + x[..., 2] - p.delta_e)
        return p.g * height

    def total_energy(self, x) -> np.ndarray:
        """Kinetic plus potential energy, shape (...)."""
        return self.kinetic_energy(x) + self.potential_energy(x)
