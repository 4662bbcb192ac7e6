"""What a closed-loop run is run on (the *what*): reference, scenario, integrator settings,
and the traces it returns. The loop itself (the *how*) is it2exp.compiled.loop.

The closed-loop state of one run is X = [x (n), x̂ (n), θ̂₀ (1), Θ (K·p)], integrated by
classical RK4 with the control law evaluated at every stage from the stage state (a
continuous-time controller, as a Simulink model of the paper would be). `method="zoh"`
instead holds u over each step, which destabilises this high-gain loop; it is kept to
show that. Per stage: the actuator output comes from the backlash closed form along the
monotone path from the last accepted sample (no numerical du/dt); the delayed state from a
cubic-Hermite history buffer. A run whose state turns non-finite or leaves
`divergence_bound` is frozen and marked diverged at that time; the rest go on.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from .delay import NoDelay
from .hysteresis import limits
from .options import Method


@dataclass(frozen=True)
class Reference:
    """y_m,i(t) = offset_i + amplitude_i sin(ω_i t + φ_i), with the derivatives x_d needs.

    `desired(t)` returns x_d (n,) = [y_1m, …, y_1m^(r_1−1), y_2m, …] and y_m^(r) (m,).
    """

    amplitude: Sequence[float]
    omega: Sequence[float]
    phase: Sequence[float]
    offset: Sequence[float]
    relative_degrees: Sequence[int]

    def derivative(self, i: int, k: int, t: float) -> float:
        """The k-th time derivative of y_i,m at t."""
        a, w = self.amplitude[i], self.omega[i]
        value = a * w**k * np.sin(w * t + self.phase[i] + k * np.pi / 2)
        return value + (self.offset[i] if k == 0 else 0.0)

    def desired(self, t: float):
        x_d = [self.derivative(i, k, t) for i, r in enumerate(self.relative_degrees) for k in range(r)]
        y_m_r = [self.derivative(i, r, t) for i, r in enumerate(self.relative_degrees)]
        return np.array(x_d), np.array(y_m_r)

    def output(self, t: float) -> np.ndarray:
        return np.array([self.derivative(i, 0, t) for i in range(len(self.relative_degrees))])


@dataclass(frozen=True)
class Backlash:
    """Backlash-like hysteresis parameters (4) and the initial actuator output ω(0)."""

    alpha: float
    c: float
    b1: float
    w0: float = 0.0

    def __post_init__(self):
        limits(self.alpha, self.c, self.b1)  # validates: alpha > 0, c > 0, finite


@dataclass(frozen=True)
class Scenario:
    """What the loop is run on: everything but plant and controller.

    disturbance: d(t) -> (N, m) or None; noise: (n_steps + 1, N, m) measurement noise
    on y, sampled on the grid and held over each step, or None.
    """

    reference: Reference
    delay: object = field(default_factory=NoDelay)
    delayed_channels: tuple = ()
    backlash: Optional[Backlash] = None
    disturbance: Optional[Callable[[float], np.ndarray]] = None
    noise: Optional[np.ndarray] = None


@dataclass(frozen=True)
class Settings:
    """The integrator's settings, from the config's `sim` node (whose schema, it2exp.config.SimConf,
    holds their defaults): n_steps steps of dt by `method`; a run is diverged once |X| exceeds
    divergence_bound; every record_every-th step is recorded."""

    dt: float
    n_steps: int
    method: Method
    divergence_bound: float
    record_every: int


@dataclass
class Result:
    """Traces (batch-first) of one simulate() call."""

    t: np.ndarray  # (T,)
    y_ref: np.ndarray  # (T, m)
    y: np.ndarray  # (N, T, m) true output Cᵀx
    u: np.ndarray  # (N, T, m) commanded
    u_applied: np.ndarray  # (N, T, m) after the hysteresis
    x: np.ndarray  # (N, T, n)
    x_hat: np.ndarray  # (N, T, n)
    theta0_hat: np.ndarray  # (N, T)
    theta1_norm: np.ndarray  # (N, T)
    theta2_norm: np.ndarray  # (N, T)
    diverged: np.ndarray  # (N,) bool
    diverged_time: np.ndarray  # (N,) nan when not diverged
    Theta_final: np.ndarray  # (N, K, p) adaptive parameters at the end (frozen at divergence)
    # ∫|y − y_m| dt and ∫|u| dt (N, m) integrated by the loop at every step, whatever is
    # recorded (trapezoid rule on the simulation grid); None from a loop that has none
    iae: np.ndarray | None = None
    iau: np.ndarray | None = None
