"""The laws of the built-in controllers, each one function of the loop's law signature
(it2exp.compiled.loop.controller_law): the fuzzy law (31), (40)–(47) of IAIT2F and of the
baseline of [24], and the comparators PD, computed torque, Slotine–Li and sliding mode.

Each is a kernel function: it2exp.compiled.kernel compiles it into the closed loop of
each plant it runs on, with `plant_lanes` and `plant_regressor` bound to that plant's
definition. Their controllers (what they read, their adaptive states and gains) are
the plug-in classes of it2exp.control.plugins.
"""
from __future__ import annotations

import math

from ..compiled.loop import (approximate, copy, jit, kernel_function, plant_lanes, plant_regressor, project,
                             solve_gain)


# ===================================================================== the fuzzy law


@kernel_function
def fuzzy_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """The IAIT2F law (40)–(47), or without u_a, u_s, θ̂₀ the baseline of [24] (errata 9):
    u (40), the observer's input term of (29), the rates of θ̂₀ (31) and Θ (44)–(47)."""
    n, m, K, p = c.n, c.m, c.K, c.p
    L = X.shape[1]
    x_hat, theta0_row, Theta = n, 2 * n, 2 * n + 1
    compensators = c.compensators
    values, regressor = ws.values, ws.regressor
    approximate(c.approximator, c.weight, X, x_hat, Theta, K, p, c.centres, c.delta, c.sigma,
                ws.lower, ws.upper, values, regressor, ws.ys, ws.scan, ws.switch)
    F_hat, G_hat = ws.F_hat, ws.G_hat
    nominal = c.has_nominal
    if nominal:  # F₀₁, G₀ (Remark 2): the plant's drift and gain at x̂, nominal parameters
        plant_lanes(ws.nominal_P, X, x_hat, F_hat, G_hat)
    for i in range(m):
        for l in range(L):
            F_hat[i, l] = values[i, l] + (F_hat[i, l] if nominal else 0.0)  # (27) (+ F₀₁)
        for j in range(m):
            for l in range(L):
                G_hat[i, j, l] = values[m + i * m + j, l] + (G_hat[i, j, l] if nominal else 0.0)  # (28) (+ G₀)
    if c.g_min > 0.0:  # errata 9b: Ĝ projected onto {½(Ĝ + Ĝᵀ) ⪰ g_min I}
        floor_symmetric_part(G_hat, c.g_min)
    e_y, robust, theta0_term, v = ws.e_y, ws.robust, ws.theta0_term, ws.v
    norm_sq = 0.0
    for a in range(n):
        norm_sq += x_d[a] * x_d[a]
    y_m_norm = math.sqrt(norm_sq)  # ‖Y_m‖ = ‖x_d‖ as used in (57)
    for i in range(m):
        for l in range(L):
            robust[i, l] = 0.0
            v[i, l] = y_m_r[i]
        for j in range(m):
            R_ij = c.R_inv[i, j]
            for l in range(L):
                robust[i, l] -= R_ij * e_y[j, l]  # (41): u_inf = −R⁻¹ Cᵀe
        for a in range(n):
            K_C_ai, P1_K_O_ai, x_d_a = c.K_C[a, i], c.P1_K_O[a, i], x_d[a]
            for l in range(L):
                e_hat = x_d_a - X[x_hat + a, l]  # ê = x_d − x̂
                v[i, l] += K_C_ai * e_hat  # K_Cᵀ ê
                if compensators:
                    robust[i, l] += P1_K_O_ai * e_hat  # (43): u_s = K_Oᵀ P₁ ê
        for l in range(L):
            if compensators:
                robust[i, l] -= e_y[i, l] * y_m_norm  # (42): u_a
                theta0_term[i, l] = 0.5 * X[theta0_row, l] * e_y[i, l]
            else:  # the baseline of [24] (errata 9): no u_a, u_s, θ̂₀
                theta0_term[i, l] = 0.0
            v[i, l] += -F_hat[i, l] + robust[i, l] - theta0_term[i, l]  # (40)
    if hold:
        copy(u_hold, u)
    else:
        solve_gain(G_hat, v, c.regularised, c.epsilon, u, ws.solve)  # (40): u = [Ĝ + G₀]⁻¹ (…)
    applied = ws.applied
    for i in range(m):  # (29): F̂ + Ĝ u − u_r + ½ θ̂₀ Cᵀe
        for l in range(L):
            applied[i, l] = F_hat[i, l] - robust[i, l] + theta0_term[i, l]
        for j in range(m):
            for l in range(L):
                applied[i, l] += G_hat[i, j, l] * u[j, l]
    if compensators:
        for i in range(m):
            for l in range(L):
                dX[theta0_row, l] += c.gamma0 * e_y[i, l] * e_y[i, l]  # (31)
    for i in range(m):  # (44): θ̇_fi = γ₁ Γ Cᵀe, and (45): θ̇_gij = γ₂ Φ Cᵀe u_j (errata 2: adapt_sign)
        for e in range(p):
            for l in range(L):
                dX[Theta + i * p + e, l] = c.gain1 * regressor[i * p + e, l] * e_y[i, l]
        for j in range(m):
            row = (m + i * m + j) * p
            for e in range(p):
                for l in range(L):
                    dX[Theta + row + e, l] = c.gain2 * regressor[row + e, l] * e_y[i, l] * u[j, l]
    project(X, dX, Theta, m * p, c.D1, ws.scan)  # (46)
    project(X, dX, Theta + m * p, m * m * p, c.D2, ws.scan)  # (47)


@jit
def floor_symmetric_part(G, g_min):
    """G ← the Frobenius-nearest matrix whose symmetric part S = ½(G + Gᵀ) has every
    eigenvalue ≥ g_min, per lane: S's eigenvalues below g_min are raised to it, the skew
    part kept. Then σ_min(G) ≥ λ_min(S) ≥ g_min, and the map is continuous (a projection
    onto a convex set), so det G never changes sign. m ≤ 2 (engine.py refuses more)."""
    m = G.shape[0]
    L = G.shape[2]
    if m == 1:
        for l in range(L):
            G[0, 0, l] = max(G[0, 0, l], g_min)
        return
    for l in range(L):
        a, d, b = G[0, 0, l], G[1, 1, l], 0.5 * (G[0, 1, l] + G[1, 0, l])
        half_gap = math.sqrt(0.25 * (a - d) * (a - d) + b * b)
        low, high = 0.5 * (a + d) - half_gap, 0.5 * (a + d) + half_gap  # S's eigenvalues
        if low >= g_min:
            continue
        if half_gap == 0.0:  # S = low·I: any basis
            for i in range(2):
                G[i, i, l] += g_min - low
            continue
        # unit eigenvector (cos, sin) of `high`: S − low·I = 2·half_gap·(cos, sin)(cos, sin)ᵀ
        c_sq = (a - low) / (2.0 * half_gap)
        cs = b / (2.0 * half_gap)
        s_sq = (d - low) / (2.0 * half_gap)
        raise_low = g_min - low
        raise_high = max(g_min - high, 0.0)
        # S' = S + raise_low·(I − vvᵀ) + raise_high·vvᵀ, v the eigenvector of `high`
        G[0, 0, l] += raise_low * (1.0 - c_sq) + raise_high * c_sq
        G[1, 1, l] += raise_low * (1.0 - s_sq) + raise_high * s_sq
        G[0, 1, l] += (raise_high - raise_low) * cs
        G[1, 0, l] += (raise_high - raise_low) * cs


# ===================================================================== the comparators


@jit
def feedback_row(c):
    """Where a comparator reads the state: x̂ (rows n …, output feedback through the
    observer (29)) or, with controller.feedback=state, the plant's x (rows 0 …)."""
    return 0 if c.state_feedback else c.n


@jit
def add_state_feedback(c, X, x_d, out):
    """out += K_Cᵀ (x_d − x̂) (13) in every lane, x̂ or x as feedback_row says."""
    row = feedback_row(c)
    L = X.shape[1]
    for i in range(c.m):
        for a in range(c.n):
            K_C_ai, x_d_a = c.K_C[a, i], x_d[a]
            for l in range(L):
                out[i, l] += K_C_ai * (x_d_a - X[row + a, l])


@kernel_function
def pd_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """Decentralised PD without a model: u = K_Cᵀ (x_d − x̂), i.e. on each joint
    u_i = k_p,i (y_m,i − ŷ_i) + k_d,i (ẏ_m,i − ŷ̇_i) with the gains of K_C (13) (the K_C
    poles for a unit-inertia joint); the observer is a linear differentiator (applied = 0)."""
    L = X.shape[1]
    for i in range(c.m):
        for l in range(L):
            u[i, l] = 0.0
            ws.applied[i, l] = 0.0
    add_state_feedback(c, X, x_d, u)
    if hold:
        copy(u_hold, u)


@kernel_function
def computed_torque_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """Computed torque (exact feedback linearisation): u = G(x̂)⁻¹ (y_m^(r) + K_Cᵀ ê − F(x̂))
    with the nominal plant's F, G (10), so the error obeys ê^(r) + K_Cᵀ ê = 0 (13) once x̂ = x;
    the observer (29) runs with the same model (applied = F + G u)."""
    m = c.m
    L = X.shape[1]
    F_hat, G_hat, v = ws.F_hat, ws.G_hat, ws.v
    plant_lanes(ws.nominal_P, X, feedback_row(c), F_hat, G_hat)
    for i in range(m):
        for l in range(L):
            v[i, l] = y_m_r[i] - F_hat[i, l]
    add_state_feedback(c, X, x_d, v)
    if hold:
        copy(u_hold, u)
    else:
        solve_gain(G_hat, v, False, 0.0, u, ws.solve)
    for i in range(m):
        for l in range(L):
            ws.applied[i, l] = F_hat[i, l]
        for j in range(m):
            for l in range(L):
                ws.applied[i, l] += G_hat[i, j, l] * u[j, l]


@kernel_function
def slotine_li_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """Slotine & Li's adaptive manipulator controller for the arm (64) (Applied Nonlinear
    Control, Sect. 9.2), the estimates â at the Θ rows:

        s = q̃̇ + Λ q̃,  q̇_r = q̇_d − Λ q̃,  q̈_r = q̈_d − Λ q̃̇,  q̃ = q − q_d,
        u = Y(q, q̇, q̇_r, q̈_r) â − K_D s,  â̇ = −Γ Yᵀ s,

    Y â = M(q) q̈_r + C(q, q̇) q̇_r (+ g(q) for the vertical arm) linear in â, Y the
    plant's `regressor` (Robot2Dof: â = (a_1 … a_4) of (64); Robot2DofVertical: also
    (g(m_1 l_c1 + m_e l_1), g m_e l_ce cos δ_e, g m_e l_ce sin δ_e)).
    q, q̇ from x̂ (the observer (29) a linear differentiator, applied = 0) or, with
    controller.feedback=state, from x. c.gains = [Λ₁, Λ₂, K_D,1, K_D,2, Γ₁ … Γ_P]."""
    n = c.n
    L = X.shape[1]
    row, a_row = feedback_row(c), 2 * n + 1
    P = c.K * c.p  # the adapted parameters â
    lam1, lam2, kd1, kd2 = c.gains[0], c.gains[1], c.gains[2], c.gains[3]
    Gamma = c.gains[4:]
    Y = ws.Y
    for l in range(L):
        q1, dq1, q2, dq2 = X[row, l], X[row + 1, l], X[row + 2, l], X[row + 3, l]
        e1, de1, e2, de2 = q1 - x_d[0], dq1 - x_d[1], q2 - x_d[2], dq2 - x_d[3]
        vr1, vr2 = x_d[1] - lam1 * e1, x_d[3] - lam2 * e2  # q̇_r
        ar1, ar2 = y_m_r[0] - lam1 * de1, y_m_r[1] - lam2 * de2  # q̈_r
        s1, s2 = de1 + lam1 * e1, de2 + lam2 * e2
        plant_regressor(X[row:, l], ws.nominal_P[l], vr1, vr2, ar1, ar2, Y)  # Y (m, P) of the plant
        u1, u2 = -kd1 * s1, -kd2 * s2
        for k in range(P):
            u1 += Y[0, k] * X[a_row + k, l]
            u2 += Y[1, k] * X[a_row + k, l]
            dX[a_row + k, l] = -Gamma[k] * (Y[0, k] * s1 + Y[1, k] * s2)
        u[0, l], u[1, l] = u1, u2
        ws.applied[0, l], ws.applied[1, l] = 0.0, 0.0
    if hold:
        copy(u_hold, u)


@kernel_function
def sliding_mode_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """Sliding mode with a boundary layer, no model (Slotine & Li 1991, Sect. 7.2), on
    every channel of relative degree 2: s_i = q̃̇_i + Λ_i q̃_i (q̃ = y − y_m),
    u_i = −K_D,i s_i − K_i sat(s_i / φ_i); the observer a linear differentiator (applied = 0).
    c.gains = [Λ (m), K_D (m), K (m), φ (m)]."""
    m = c.m
    L = X.shape[1]
    row = feedback_row(c)
    for i in range(m):
        lam, kd, k, phi = c.gains[i], c.gains[m + i], c.gains[2 * m + i], c.gains[3 * m + i]
        a = 2 * i  # channel i's block [y_i, ẏ_i] of (10)
        for l in range(L):
            s = (X[row + a + 1, l] - x_d[a + 1]) + lam * (X[row + a, l] - x_d[a])
            u[i, l] = -kd * s - k * max(-1.0, min(1.0, s / phi))
            ws.applied[i, l] = 0.0
    if hold:
        copy(u_hold, u)
