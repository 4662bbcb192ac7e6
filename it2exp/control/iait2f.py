"""The gains and settings of the observer-based indirect adaptive fuzzy output-feedback
controller, (29)–(31), (40)–(47). The laws themselves are written once, in
it2exp.control.laws, and their controllers are plug-ins (it2exp.control.plugins);
`Controller` is what the compiled loop is built from.

Array shapes (batch-first, N runs; n = Σ r_i states, m outputs, p parameters per
fuzzy system, K = m + m² fuzzy systems):
- x̂ (N, n), y (N, m), θ̂₀ (N,);
- Θ (N, K, p): rows 0..m−1 are θ_{f_i} (Θ₁ of (27)); row m + i·m + j is θ_{g_ij} (Θ₂ of (28)).

Two variants share the fuzzy law:
- ``iait2f``: the paper's controller, (40) with u_inf, u_a, u_s and the adaptive θ̂₀.
- ``baseline``: our reading of the type-1 method of [24] (errata 9): the same observer
  and indirect adaptive law without u_a, u_s and θ̂₀ (held at 0).

Comparators use no fuzzy system (each one law function in it2exp.control.laws), e.g.:
- ``pd``: decentralised PD, u = K_Cᵀ(x_d − x̂), no model;
- ``computed_torque``: u = G(x̂)⁻¹(y_m^(r) + K_Cᵀê − F(x̂)) with the nominal plant's F, G;
- ``slotine_li``: Slotine & Li's adaptive controller with the regressor of (64).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np



@dataclass(frozen=True)
class Controller:
    """Gains and settings of the IAIT2F (or baseline) controller.

    A, B, C: the block structure of (10); K_C, K_O: (n, m) gains of (13), (29);
    P1: the solution of (13) used by u_s (43); R_inv: R⁻¹ of (41);
    gamma0, gamma1, gamma2: adaptation gains of (31), (44), (45);
    D1, D2: radii of Ω₁, Ω₂ (36)–(37) for the projection;
    adapt_sign: +1 for Θ̇ = +γΓCᵀe (derived from V̇ with (39) written with −Θ̃,
      errata 2), −1 for the sign printed in (44)–(45);
    kind: controller.kind; law: its law function (the plug-in's ``law``);
    fuzzy: the law reads the approximators; compensators: the fuzzy law's u_a, u_s, θ̂₀;
    epsilon: Tikhonov weight of the regularised inverse of Ĝ + G₀ (Remark 3), None for
      the plain inverse;
    approximator: evaluates all K fuzzy systems at x̂ (see it2exp.fuzzy.approximator);
    nominal: the plant whose drift and input_gain are F₀₁(x̂), G₀(x̂) (the config's plant at
      its nominal parameters), None for zero (Remark 2: fully unknown model); computed
      torque's model F, G;
    g_min: > 0 projects Ĝ onto {½(Ĝ + Ĝᵀ) ⪰ g_min I} before it is inverted (errata 9b);
      0 for none;
    state_feedback: a comparator reads x instead of x̂ (controller.feedback=state);
    gains: a comparator's own gains, flat, in the order its law reads them (controller.<kind>:
      Slotine–Li's Λ, K_D per joint then Γ per parameter), None for the fuzzy law;
    params: the plug-in's own Params (controller.params), None for none.

    References
    ----------
    J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991, Sect. 9.2.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K_C: np.ndarray
    K_O: np.ndarray
    P1: np.ndarray
    R_inv: np.ndarray
    gamma0: float
    gamma1: float
    gamma2: float
    D1: float
    D2: float
    adapt_sign: float
    kind: str
    epsilon: Optional[float]
    approximator: Optional[object]
    law: Optional[Callable] = None
    fuzzy: bool = True
    compensators: bool = True
    nominal: Optional[object] = None
    g_min: float = 0.0
    state_feedback: bool = False
    gains: Optional[np.ndarray] = None
    params: Optional[object] = None

    @property
    def m(self) -> int:
        return self.C.shape[1]

    @property
    def n_systems(self) -> int:
        return self.m + self.m**2

    def approximations(self, x_hat: np.ndarray, Theta: np.ndarray):
        """F̂₀₁ + F̂₁ (N, m), G₀ + Ĝ (N, m, m) and the regressors Γ (N, m, p), Φ (N, m, m, p)."""
        m = self.m
        values, regressor = self.approximator.evaluate_unchecked(x_hat, Theta)
        F_hat = values[:, :m]  # (27)
        G_hat = values[:, m:].reshape(-1, m, m)  # (28)
        if self.nominal is not None:
            F_hat = F_hat + self.nominal.drift_unchecked(x_hat)
            G_hat = G_hat + self.nominal.input_gain_unchecked(x_hat)
        return F_hat, G_hat, regressor[:, :m], regressor[:, m:].reshape(regressor.shape[0], m, m, -1)
