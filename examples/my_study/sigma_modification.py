"""A variant of one adaptive law (docs/extending.md, step 3): σ-modification of (44),

    θ̇_fi = γ₁ Γ Cᵀe − σ θ_fi,

which keeps θ̂_f bounded without the projection (46) (Ioannou & Sun, Robust Adaptive
Control, 1996, Sect. 8.4.1). Everything else is the IAIT2F law (40)–(47).
"""
from dataclasses import dataclass

from it2exp.control.laws import fuzzy_law
from it2exp.control.plugins import IAIT2F
from it2exp.plugin import kernel_function


@dataclass
class SigmaParams:
    sigma: float = 0.1  # the leakage σ ≥ 0 of θ_f's law

    def __post_init__(self):
        if not self.sigma >= 0:
            raise ValueError(f"sigma must be >= 0, got {self.sigma}")


@kernel_function
def sigma_modified_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """The IAIT2F law, then −σ θ_f added to the rates of θ_f (rows 2n + 1 … of X)."""
    fuzzy_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX)
    sigma, Theta = c.params[0].sigma, 2 * c.n + 1
    for e in range(c.m * c.p):
        for l in range(X.shape[1]):
            dX[Theta + e, l] -= sigma * X[Theta + e, l]  # σ-modification of (44)


class SigmaModification(IAIT2F):
    law = staticmethod(sigma_modified_law)
    Params = SigmaParams
