"""Inverted pendulum on a cart, the classic SISO benchmark of adaptive fuzzy control (m = 1, r = 2).

Source: L.-X. Wang, *Adaptive Fuzzy Systems and Control: Design and Stability
Analysis* (Prentice Hall, 1994), the inverted-pendulum example (also Wang, "Stable
adaptive fuzzy control of nonlinear systems", IEEE Trans. Fuzzy Syst. 1(2), 1993):

    ẋ_1 = x_2,
    ẋ_2 = [g sin x_1 − m l x_2² cos x_1 sin x_1 / (m_c + m)] / [l (4/3 − m cos² x_1 / (m_c + m))]
          + [cos x_1 / (m_c + m)] / [l (4/3 − m cos² x_1 / (m_c + m))] · u,

x_1 = θ the pole angle from the upright, u the force on the cart, l the half-length
of the pole, with Wang's values g = 9.8 m/s², m_c = 1 kg, m = 0.1 kg, l = 0.5 m.
G(x) vanishes at x_1 = ±π/2 (Assumption 1 holds only for |x_1| < π/2, as in Wang).
With u = 0 the energy ½ m l² (4/3 − m cos² x_1/(m_c + m)) x_2² + m g l cos x_1 is
conserved (cart momentum eliminated).
"""

from __future__ import annotations

import numpy as np

from .base import Plant


class InvertedPendulum(Plant):
    """Wang's (1994) inverted pendulum on a cart; see the module docstring."""

    name = "inverted_pendulum"
    relative_degrees = (2,)
    state_names = ("theta", "theta_dot")
    state_units = ("rad", "rad/s")
    output_names = ("theta",)
    output_units = ("rad",)
    input_names = ("force",)
    input_units = ("N",)
    DEFAULTS = {"g": 9.8, "mc": 1.0, "m": 0.1, "l": 0.5}
    POSITIVE = frozenset({"mc", "m", "l"})

    def kernel_coefficients(self, p) -> dict:
        return dict(g=p.g, m=p.m, l=p.l, total_mass=p.mc + p.m, ml=p.m * p.l)

    @staticmethod
    def drift_and_gain(x, k, F, G):
        c0, s0, omega = np.cos(x[0]), np.sin(x[0]), x[1]
        denominator = k.l * (4.0 / 3.0 - k.m * c0 * c0 / k.total_mass)
        F[0] = (k.g * s0 - k.ml * omega * omega * c0 * s0 / k.total_mass) / denominator
        G[0, 0] = c0 / k.total_mass / denominator
