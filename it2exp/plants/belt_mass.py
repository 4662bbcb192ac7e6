"""A plant with unequal relative degrees, m = 2, r = (1, 2): a belt driving a sprung mass.

Constructed for this project (no literature source) to exercise r_1 ≠ r_2 through
the same base class. Two lumped bodies:

* a belt of mass m_b whose velocity v is output 1 (relative degree 1), with viscous
  drag b_b, driven by force u_1;
* a mass m_s at position p (output 2, relative degree 2) on a hardening (Duffing)
  spring k p + k_3 p³, dragged by the belt through a viscous coupling b_c (v − ṗ),
  and pushed by an actuator u_2 mounted on the belt (so the belt feels −u_2):

    m_b v̇ = u_1 − u_2 − b_b v − b_c (v − ṗ),
    m_s p̈ = u_2 − k p − k_3 p³ + b_c (v − ṗ).

x = [v, p, ṗ], y = [v, p]. G = [[1/m_b, −1/m_b], [0, 1/m_s]] is constant with
det G = 1/(m_b m_s) ≠ 0. Power balance: with E = ½ m_b v² + ½ m_s ṗ² + ½ k p² + ¼ k_3 p⁴,
dE/dt = u_1 v + u_2 (ṗ − v) − b_b v² − b_c (v − ṗ)². Everything is smooth.
"""

from __future__ import annotations

from .base import Plant


class BeltMass(Plant):
    """Belt (first order) viscously coupled to a Duffing mass (second order); see the module docstring."""

    name = "belt_mass"
    relative_degrees = (1, 2)
    state_names = ("v_belt", "p_mass", "p_mass_dot")
    state_units = ("m/s", "m", "m/s")
    output_names = ("v_belt", "p_mass")
    output_units = ("m/s", "m")
    input_names = ("u_belt", "u_mass")
    input_units = ("N", "N")
    DEFAULTS = {"m_b": 2.0, "b_b": 0.5, "b_c": 0.8, "m_s": 1.0, "k": 4.0, "k3": 1.0}
    POSITIVE = frozenset({"m_b", "m_s"})

    @staticmethod
    def drift_and_gain(x, k, F, G):
        v, position, velocity = x[0], x[1], x[2]
        coupling = k.b_c * (v - velocity)
        F[0] = (-k.b_b * v - coupling) / k.m_b
        F[1] = (-k.k * position - k.k3 * position * position * position + coupling) / k.m_s
        G[0, 0], G[0, 1], G[1, 0], G[1, 1] = 1.0 / k.m_b, -1.0 / k.m_b, 0.0, 1.0 / k.m_s
