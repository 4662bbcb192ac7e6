"""Time-varying delays τ(t) of (1)–(3) and a batched history buffer for x(t − τ(t)).

Case 2 of the paper (67) uses τ(t) = 0.04 sin t, which is negative half the time
(it would ask for a future state; errata item 6). ``SinusoidalDelay`` therefore
takes a policy for the negative half: ``"abs"`` uses |τ| (default), ``"clip"``
uses max(τ, 0). Every policy returns τ ≥ 0 and its bound ``max_delay`` (τ_0 of (2)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .options import NegativeDelay


def _finite_scalar(value, owner: str, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise ValueError(f"{owner}: {field} must be a finite real scalar, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class NoDelay:
    """τ(t) = 0."""

    @property
    def max_delay(self) -> float:
        return 0.0

    def tau(self, t) -> float:
        _finite_scalar(t, "NoDelay.tau", "t")
        return 0.0


class ConstantDelay:
    """τ(t) = tau ≥ 0."""

    def __init__(self, tau: float):
        self._tau = _finite_scalar(tau, "ConstantDelay", "tau")
        if self._tau < 0:
            raise ValueError(f"ConstantDelay: tau must be ≥ 0, got {tau!r}")

    def __repr__(self) -> str:
        return f"ConstantDelay(tau={self._tau!r})"

    @property
    def max_delay(self) -> float:
        return self._tau

    def tau(self, t) -> float:
        _finite_scalar(t, "ConstantDelay.tau", "t")
        return self._tau


@dataclass(frozen=True)
class SinusoidalDelay:
    """τ(t) = a sin(ωt) (Sect. 5.2: a = 0.04, ω = 1), made non-negative by the policy ``negative``.

    ``"abs"``: |a sin ωt|; ``"clip"``: max(a sin ωt, 0). ``max_delay`` = |a|. Condition (3),
    τ̇ ≤ τ_1 < 1, holds when |a ω| < 1 (0.04 in the paper); it is not enforced here.
    """

    amplitude: float
    omega: float
    negative: NegativeDelay = NegativeDelay.abs

    def __post_init__(self):
        _finite_scalar(self.amplitude, "SinusoidalDelay", "amplitude")
        _finite_scalar(self.omega, "SinusoidalDelay", "omega")
        if self.negative not in tuple(NegativeDelay):
            raise ValueError(f"SinusoidalDelay: negative must be one of {', '.join(NegativeDelay)}, got {self.negative!r}")

    @property
    def max_delay(self) -> float:
        return abs(float(self.amplitude))

    def tau(self, t) -> float:
        raw = self.amplitude * math.sin(self.omega * _finite_scalar(t, "SinusoidalDelay.tau", "t"))
        return abs(raw) if self.negative == NegativeDelay.abs else max(raw, 0.0)


class HistoryBuffer:
    """Past states of N runs on the grid t_k = k·dt, queried at any t by cubic Hermite interpolation.

    * t ≤ 0: the initial function of the delay equation is the constant x(t) = x0.
    * t_k ≤ t ≤ t_{k+1} (both pushed): the cubic Hermite interpolant of (x_k, ẋ_k, x_{k+1}, ẋ_{k+1}).
      Its error is ≤ dt⁴/384 · max|x⁗| = O(dt⁴) (≈ 2.6e-11·max|x⁗| at dt = 0.01). That is
      enough for RK4: the delayed value enters a step only through dt·f, so it adds
      O(dt⁵) per step — RK4's own local error — and the method keeps its global O(dt⁴).
    * t beyond the last pushed point t_L (τ(t) smaller than the offset of an RK4 stage of the
      current step): first-order extrapolation x_L + (t − t_L) ẋ_L, error ≤ ½ (t − t_L)² max|ẍ|
      = O(dt²). Allowed only up to one step ahead. Where τ < dt (e.g. near the zeros of
      0.04 sin t) this lowers the local order of the step to O(dt³).

    Memory is fixed: a ring of ceil(max_delay/dt) + 3 points.
    """

    def __init__(self, x0, dt: float, max_delay: float):
        self._dt = _finite_scalar(dt, "HistoryBuffer", "dt")
        max_delay = _finite_scalar(max_delay, "HistoryBuffer", "max_delay")
        if self._dt <= 0:
            raise ValueError(f"HistoryBuffer: dt must be > 0, got {dt!r}")
        if max_delay < 0:
            raise ValueError(f"HistoryBuffer: max_delay must be ≥ 0, got {max_delay!r}")
        self._x0 = self._checked_state(x0, "x0", None)
        self._size = math.ceil(max_delay / self._dt) + 3
        self._x = np.empty((self._size,) + self._x0.shape)
        self._xdot = np.empty_like(self._x)
        self._count = 0  # points pushed so far; the last one is t = (count − 1)·dt

    @property
    def capacity(self) -> int:
        """Number of grid points kept: ceil(max_delay/dt) + 3."""
        return self._size

    @staticmethod
    def _checked_state(value, field: str, shape) -> np.ndarray:
        arr = np.array(value, dtype=float)
        if arr.ndim < 1 or (shape is not None and arr.shape != shape):
            raise ValueError(f"HistoryBuffer: {field} must have shape {shape or '(N, n)'}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"HistoryBuffer: {field} must be finite")
        return arr

    def push(self, t: float, x, xdot, checked: bool = True) -> None:
        """Store (x(t_k), ẋ(t_k)) at the next grid point t_k = k·dt (k = 0, 1, …).

        `checked=False` skips the shape/finiteness checks of x and ẋ (the simulator's hot
        loop: a diverging run's non-finite ẋ is its own and must not stop the batch).
        """
        t = _finite_scalar(t, "HistoryBuffer.push", "t")
        expected = self._count * self._dt
        if abs(t - expected) > 1e-6 * self._dt:
            raise ValueError(f"HistoryBuffer.push: t must be the next grid point {expected!r}, got {t!r}")
        slot = self._count % self._size
        if checked:
            x, xdot = self._checked_state(x, "x", self._x0.shape), self._checked_state(xdot, "xdot", self._x0.shape)
        self._x[slot], self._xdot[slot] = x, xdot
        self._count += 1

    def query(self, t_query: float) -> np.ndarray:
        """x(t_query), shape (N, n) (see the class docstring for the three regimes)."""
        t = _finite_scalar(t_query, "HistoryBuffer.query", "t_query")
        if t <= 0.0:
            return self._x0.copy()  # the initial function: x(t) = x0 for t ≤ 0
        if self._count == 0:
            raise ValueError(f"HistoryBuffer.query: t_query = {t!r} > 0 but no state was pushed (push t = 0 first)")
        last = self._count - 1
        ahead = t - last * self._dt
        if ahead >= 0.0:
            if ahead > self._dt * (1 + 1e-9):
                raise ValueError(f"HistoryBuffer.query: t_query = {t!r} is more than one step dt past the last pushed point")
            slot = last % self._size
            return self._x[slot] + ahead * self._xdot[slot]  # first-order extrapolation
        k = min(int(t // self._dt), last - 1)  # t < t_L, so the segment [t_k, t_{k+1}] is pushed
        if k < self._count - self._size:
            raise ValueError(f"HistoryBuffer.query: t_query = {t!r} is older than the kept history (max_delay too small)")
        return self._hermite(k, t / self._dt - k)

    def _hermite(self, k: int, s: float) -> np.ndarray:
        """Cubic Hermite interpolant on [t_k, t_{k+1}] at t_k + s·dt."""
        a, b = k % self._size, (k + 1) % self._size
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, 3 * s2 - 2 * s3, s3 - s2
        return h00 * self._x[a] + (h10 * self._dt) * self._xdot[a] + h01 * self._x[b] + (h11 * self._dt) * self._xdot[b]
