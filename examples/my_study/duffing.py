"""A controlled Duffing oscillator, a plant of the user's (docs/extending.md, step 1).

    p̈ = −δ ṗ − α p − β p³ + b (1 + 0.3 cos p) u,   x = [p, ṗ],  y = p,

SISO, relative degree 2, so of the class (1)/(10) with F = −δ ṗ − α p − β p³ and
G = b (1 + 0.3 cos p) > 0 for b > 0 (Assumption 1). With u = 0 and δ = 0 the energy
½ ṗ² + ½ α p² + ¼ β p⁴ is conserved.
"""
import numpy as np

from it2exp.plants import Plant


class Duffing(Plant):
    """The controlled Duffing oscillator of the module docstring."""

    name = "duffing"
    relative_degrees = (2,)
    state_names = ("p", "p_dot")
    state_units = ("m", "m/s")
    output_names = ("p",)
    output_units = ("m",)
    input_names = ("u",)
    input_units = ("N",)
    DEFAULTS = {"delta": 0.2, "alpha": 1.0, "beta": 0.5, "b": 1.0}
    POSITIVE = frozenset({"b"})

    @staticmethod
    def drift_and_gain(x, k, F, G):
        p, v = x[0], x[1]
        F[0] = -k.delta * v - k.alpha * p - k.beta * p * p * p
        G[0, 0] = k.b * (1.0 + 0.3 * np.cos(p))
