"""The plant table of the engine: which kernel computes a plant's F(x), G(x), and
its parameters packed for that kernel.

`PLANT_KERNELS` maps a plant class to its kernel id (loop.py) and its packer;
`pack_parameters(plant, N)` gives the (N, P) parameter rows (per-run values where the plant
holds (N,) arrays). Terms that depend only on the parameters (a_1 … a_4, m_c + m, …) are
computed by the packers with the plant's own expressions; loop.drift_and_gain computes the
state-dependent rest.
"""
from __future__ import annotations

import types

import numpy as np

from ..plants import BeltMass, InvertedPendulum, Robot2Dof, Robot2DofVertical
from .loop import BELT_MASS, INVERTED_PENDULUM, ROBOT2DOF, ROBOT2DOF_VERTICAL


def _arm_parameters(plant, p):
    a1, a2, a3, a4 = plant.coefficients(p)
    return [a1, a2, a3, a4, plant.DRIFT_SIGNS[plant.drift_sign]]


def _vertical_parameters(plant, p):
    # (g (m_1 l_c1 + m_e l_1), g m_e l_ce, δ_e) as Robot2DofVertical._gravity groups them
    return _arm_parameters(plant, p) + [p.g * (p.m1 * p.lc1 + p.me * p.l1), p.g * p.me * p.lce, p.delta_e]


def _pendulum_parameters(plant, p):
    return [p.g, p.m, p.l, p.mc + p.m, p.m * p.l]


def _belt_mass_parameters(plant, p):
    return [p.b_c, p.b_b, p.m_b, p.k, p.k3, p.m_s]


PLANT_KERNELS = {
    Robot2Dof: (ROBOT2DOF, _arm_parameters),
    Robot2DofVertical: (ROBOT2DOF_VERTICAL, _vertical_parameters),
    InvertedPendulum: (INVERTED_PENDULUM, _pendulum_parameters),
    BeltMass: (BELT_MASS, _belt_mass_parameters),
}


class UnsupportedError(ValueError):
    """A part of the loop the engine does not implement; `key` names the config key."""

    def __init__(self, key: str, what: str):
        super().__init__(f"{what} is not supported by the engine")
        self.key = key


def plant_kernel(plant, key: str = "plant") -> int:
    """The kernel id of `plant`; UnsupportedError naming the class if there is none (an
    unknown plant is never run as another)."""
    entry = PLANT_KERNELS.get(type(plant))
    if entry is None:
        known = ", ".join(cls.__name__ for cls in PLANT_KERNELS)
        raise UnsupportedError(key, f"the plant {type(plant).__name__} (the loop has {known})")
    return entry[0]


def pack_parameters(plant, N: int) -> np.ndarray:
    """(N, P) parameter rows of `plant` for its kernel (a float parameter is repeated N times)."""
    plant_kernel(plant)
    p = types.SimpleNamespace(**plant.params)  # floats, or (N,) arrays of per-run values
    columns = PLANT_KERNELS[type(plant)][1](plant, p)
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(c, dtype=float), (N,)) for c in columns], axis=1))
