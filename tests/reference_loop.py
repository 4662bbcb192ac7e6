"""An independent plain loop, for tests only: the closed loop in vectorised numpy over a
batch of runs, assembled from the numpy building blocks (it2exp.fuzzy, it2exp.plants,
it2exp.delay, it2exp.hysteresis), with the laws (29)–(31), (40)–(47) written as array
expressions. It is the oracle the engine (it2exp.compiled) is compared with to a stated
tolerance (tests/test_engine.py); it shares no code with the engine's loop.
"""
from __future__ import annotations

import dataclasses

from typing import NamedTuple, Optional

import numpy as np

from it2exp.batched import matmul, matvec, vecmat
from it2exp.delay import HistoryBuffer
from it2exp.hysteresis import step_unchecked
from it2exp.sim import Result


class Laws(NamedTuple):
    u: np.ndarray  # (N, m) commanded control (40)
    x_hat_dot: np.ndarray  # (N, n) observer (29)
    theta0_dot: np.ndarray  # (N,) (31)
    Theta_dot: np.ndarray  # (N, K, p) (44)-(45) after projection (46)-(47)


def solve_gain(self, G: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u = [Ĝ + G₀]⁻¹ v, regularised as (GᵀG + εI)⁻¹Gᵀv when ε is set (Remark 3).

    A run whose matrix is singular or non-finite gets u = NaN (the simulator then
    marks it diverged) instead of failing the whole batch.
    """
    if self.epsilon is None:
        matrix, rhs = G, v
    else:
        Gt = np.swapaxes(G, -1, -2)
        matrix = matmul(Gt, G) + self.epsilon * np.eye(G.shape[-1])
        rhs = matvec(Gt, v)
    ok = np.all(np.isfinite(matrix), axis=(-1, -2)) & np.all(np.isfinite(rhs), axis=-1)
    ok[ok] = np.abs(np.linalg.det(matrix[ok])) > 1e-300
    if np.all(ok):
        return np.linalg.solve(matrix, rhs[..., None])[..., 0]
    u = np.full_like(v, np.nan)
    u[ok] = np.linalg.solve(matrix[ok], rhs[ok][..., None])[..., 0]
    return u


def laws(self, y, x_hat, theta0, Theta, x_d, y_m_r, u_override=None) -> Laws:
    """(29)–(31), (40)–(47) at one instant for N runs; self: an it2exp Controller.

    y: measured output (N, m); x_d: desired state (n,); y_m_r: y_m^(r) (m,).
    u_override: a control held from an earlier instant (zero-order hold) instead of (40)."""
    A, B, C = self.A, self.B, self.C
    output_error = y - vecmat(x_hat, C)  # y − Cᵀx̂ = Cᵀe, measurable
    tracking_error = x_d - x_hat  # ê = x_d − x̂ (defined after (45))
    F_hat, G_hat, Gamma, Phi = self.approximations(x_hat, Theta)

    u_inf = -vecmat(output_error, self.R_inv.T)  # (41)
    if self.compensators:
        Y_m_norm = np.linalg.norm(np.broadcast_to(x_d, x_hat.shape), axis=-1, keepdims=True)
        u_a = -output_error * Y_m_norm  # (42), ‖Y_m‖ = ‖x_d‖ as used in (57)
        u_s = vecmat(tracking_error, self.P1 @ self.K_O)  # (43): K_Oᵀ P₁ ê
        theta0_term = 0.5 * theta0[:, None] * output_error
    else:
        u_a = u_s = theta0_term = np.zeros_like(output_error)
    robust = u_inf + u_a + u_s
    v = -F_hat + y_m_r + vecmat(tracking_error, self.K_C) + robust - theta0_term  # (40), F̂ includes F₀₁
    u = solve_gain(self, G_hat, v) if u_override is None else u_override

    applied_model = F_hat + matvec(G_hat, u) - robust
    x_hat_dot = (vecmat(x_hat, A.T) + vecmat(applied_model + theta0_term, B.T)
                 + vecmat(output_error, self.K_O.T))  # (29)

    if self.compensators:
        theta0_dot = self.gamma0 * np.sum(output_error**2, axis=-1)  # (31)
    else:
        theta0_dot = np.zeros_like(theta0)
    Theta1_dot = self.adapt_sign * self.gamma1 * Gamma * output_error[:, :, None]  # (44)
    Theta2_dot = self.adapt_sign * self.gamma2 * Phi * (output_error[:, :, None, None] * u[:, None, :, None])  # (45)
    m = self.m
    Theta_dot = np.concatenate(
        [project(Theta[:, :m], Theta1_dot, self.D1),  # (46)
         project(Theta[:, m:], Theta2_dot.reshape(Theta2_dot.shape[0], m * m, -1), self.D2)],  # (47)
        axis=1,
    )
    return Laws(u, x_hat_dot, theta0_dot, Theta_dot)


def project(Theta: np.ndarray, Theta_dot: np.ndarray, radius: float) -> np.ndarray:
    """Projection (46)–(47) of the update onto the ball ‖Θ‖ ≤ D (Frobenius norm per run).

    On or outside the sphere, an update pointing outward (⟨Θ, Θ̇⟩ > 0) loses its radial part:
    Θ̇ − ⟨Θ, Θ̇⟩Θ/‖Θ‖². Inside the ball the update is left as it is.
    """
    axes = tuple(range(1, Theta.ndim))
    norm_sq = np.sum(Theta**2, axis=axes)
    outward = np.sum(Theta * Theta_dot, axis=axes)
    active = (norm_sq >= radius**2 * (1 - 1e-9)) & (outward > 0)  # on the sphere up to rounding
    if not np.any(active):
        return Theta_dot
    scale = np.where(active, outward / np.where(active, norm_sq, 1.0), 0.0)
    return Theta_dot - scale.reshape((-1,) + (1,) * len(axes)) * Theta


def clip_to_ball(Theta: np.ndarray, radius: float) -> np.ndarray:
    """Rescale runs with ‖Θ‖ > D onto the sphere.

    The projected flow keeps ‖Θ‖ ≤ D exactly in continuous time; a fixed RK4 step can
    overshoot the sphere by O(dt²), which this removes after each step.
    """
    axes = tuple(range(1, Theta.ndim))
    norm = np.sqrt(np.sum(Theta**2, axis=axes))
    factor = np.where(norm > radius, radius / np.where(norm > 0, norm, 1.0), 1.0)
    return Theta * factor.reshape((-1,) + (1,) * len(axes))


class _Layout:
    """Slices of the flat closed-loop state X = [x, x̂, θ̂₀, Θ]."""

    def __init__(self, n: int, K: int, p: int):
        self.n, self.K, self.p = n, K, p
        self.x = slice(0, n)
        self.x_hat = slice(n, 2 * n)
        self.theta0 = 2 * n
        self.Theta = slice(2 * n + 1, 2 * n + 1 + K * p)
        self.size = 2 * n + 1 + K * p

    def pack(self, x, x_hat, theta0, Theta) -> np.ndarray:
        return np.concatenate([x, x_hat, theta0[:, None], Theta.reshape(len(x), -1)], axis=1)

    def Theta_of(self, X):
        return X[:, self.Theta].reshape(len(X), self.K, self.p)


def simulate(plant, controller, scenario, settings,
             x0: np.ndarray, x_hat0: np.ndarray, Theta0: np.ndarray,
             theta0_hat0: Optional[np.ndarray] = None) -> Result:
    """Run N closed loops for `settings.n_steps` steps of `settings.dt`.

    x0, x_hat0: (N, n); Theta0: (N, K, p); theta0_hat0: (N,) (default 0).
    """
    N, n = x0.shape
    m = controller.m
    layout = _Layout(n, Theta0.shape[1], Theta0.shape[2])
    theta0_hat0 = np.zeros(N) if theta0_hat0 is None else theta0_hat0
    X = layout.pack(x0, x_hat0, theta0_hat0, Theta0)
    dt, steps, every = settings.dt, settings.n_steps, settings.record_every
    T = steps // every + 1
    rec = _Recorder(N, T, n, m)
    delay = scenario.delay
    history = HistoryBuffer(x0, dt, delay.max_delay) if scenario.delayed_channels else None
    backlash = scenario.backlash
    zoh = settings.method == "zoh"
    plant_rhs = plant.fast_rhs(scenario.delayed_channels)

    def laws_at(t, X, k, u_hold=None):
        """The control laws at (t, X); k: the step whose held noise sample applies."""
        x = X[:, layout.x]
        y = vecmat(x, controller.C)
        y_meas = y if scenario.noise is None else y + scenario.noise[k]
        x_d, y_m_r = scenario.reference.desired(t)
        rates = laws(controller, y_meas, X[:, layout.x_hat], X[:, layout.theta0], layout.Theta_of(X),
                     x_d, y_m_r, u_override=u_hold)
        return rates, y

    def derivative(t, X, laws, w):
        x_delayed = None if history is None else history.query(t - delay.tau(t))
        d = None if scenario.disturbance is None else scenario.disturbance(t)
        x_dot = plant_rhs(X[:, layout.x], w, x_delayed, d)
        return np.concatenate([x_dot, laws.x_hat_dot, laws.theta0_dot[:, None],
                               laws.Theta_dot.reshape(N, -1)], axis=1)

    def actuator(u):
        """ω at a stage: the backlash closed form from the last accepted sample (5)-(6)."""
        if backlash is None:
            return u
        return step_unchecked(v_last, w_last, u, backlash.alpha, backlash.c, backlash.b1)

    active = np.ones(N, dtype=bool)
    diverged_time = np.full(N, np.nan)
    v_last = w_last = None
    with np.errstate(all="ignore"):
        for k in range(steps + 1):
            t = k * dt
            rates, y = laws_at(t, X, k)
            u = rates.u
            if backlash is not None:  # accept the sample u(t_k): ω(0) = w0 (errata 7)
                w = np.full_like(u, backlash.w0) if k == 0 else actuator(u)
                v_last, w_last = u, w
            else:
                w = u
            F = [derivative(t, X, rates, w)]
            if history is not None:
                history.push(t, X[:, layout.x], F[0][:, layout.x], checked=False)
            if k % every == 0:
                rec.record(k // every, t, X, layout, y, u, w, active, scenario.reference.output(t))
            if k == steps:
                break
            u_hold = u if zoh else None
            for fraction in (0.5, 0.5, 1.0):  # classical RK4 stages
                X_stage = X + fraction * dt * F[-1]
                laws_s, _ = laws_at(t + fraction * dt, X_stage, k, u_hold)
                F.append(derivative(t + fraction * dt, X_stage, laws_s, actuator(laws_s.u)))
            X_new = X + dt / 6.0 * (F[0] + 2 * F[1] + 2 * F[2] + F[3])
            Theta_new = layout.Theta_of(X_new)
            Theta_new = np.concatenate([clip_to_ball(Theta_new[:, :m], controller.D1),
                                        clip_to_ball(Theta_new[:, m:], controller.D2)], axis=1)
            X_new[:, layout.Theta] = Theta_new.reshape(N, -1)
            bad = active & ~(np.all(np.isfinite(X_new), axis=1)
                             & (np.max(np.abs(X_new), axis=1) <= settings.divergence_bound))
            diverged_time[bad] = t + dt
            active &= ~bad
            X = np.where(active[:, None], X_new, X)
    result = rec.result(active, diverged_time, layout.Theta_of(X))
    if every == 1:  # ∫|e|, ∫|u| on the simulation grid, as the engine integrates them (27.6)
        error = np.abs(result.y - result.y_ref)
        result = dataclasses.replace(result, iae=np.trapezoid(error, result.t, axis=1),
                                     iau=np.trapezoid(np.abs(result.u), result.t, axis=1))
    return result


class _Recorder:
    def __init__(self, N, T, n, m):
        self.t = np.zeros(T)
        self.y_ref = np.zeros((T, m))
        self.arrays = {name: np.full((N, T) + shape, np.nan) for name, shape in (
            ("y", (m,)), ("u", (m,)), ("u_applied", (m,)), ("x", (n,)), ("x_hat", (n,)),
            ("theta0_hat", ()), ("theta1_norm", ()), ("theta2_norm", ()))}
        self.m = m

    def record(self, j, t, X, layout, y, u, w, active, y_ref):
        a = self.arrays
        self.t[j] = t
        self.y_ref[j] = y_ref
        Theta = layout.Theta_of(X)
        for name, value in (("y", y), ("u", u), ("u_applied", w), ("x", X[:, layout.x]),
                            ("x_hat", X[:, layout.x_hat]), ("theta0_hat", X[:, layout.theta0]),
                            ("theta1_norm", np.sqrt(np.sum(Theta[:, :self.m] ** 2, axis=(1, 2)))),
                            ("theta2_norm", np.sqrt(np.sum(Theta[:, self.m:] ** 2, axis=(1, 2))))):
            a[name][active, j] = value[active]

    def result(self, active, diverged_time, Theta_final) -> Result:
        return Result(t=self.t, y_ref=self.y_ref, diverged=~active, diverged_time=diverged_time,
                      Theta_final=Theta_final, **self.arrays)
