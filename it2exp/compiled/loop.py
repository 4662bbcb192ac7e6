"""The closed loop, written once: plant, fuzzy approximator, observer, adaptive laws, actuator,
delay and the RK4 integrator, for a block of runs advanced together.

Read top-down: `run_block` (the step loop) → `derivative` (one RK4 stage) → `laws` (the
controller's law, the hook `controller_law` (it2exp.control.laws: `fuzzy_law` (31),
(40)–(47) for IAIT2F and the baseline of [24], and the comparators), then the observer
(29)) → `approximate` (the fuzzy systems, (17)–(28)) and `plant_lanes` (the plant's
definition, the hook `plant_definition`, (10)) → the actuator (`backlash`, (5)–(6)) and
the delay (`history_query`).

Every function is plain Python that numba compiles (`NUMBA_DISABLE_JIT=1` runs it as it is,
for a debugger). The functions marked `kernel_function` call the plug-ins through the
hooks; it2exp.compiled.kernel compiles a copy of them per plant and law, with the hooks
bound. The others are compiled once, for every kernel. Layout: each per-run quantity is a row of a 2-D array whose last axis is
the lane (one run of the block per lane), and every loop over lanes is innermost, so the
compiler turns it into vector instructions across runs; the lane count L is a run-time
value (one compiled specialisation for every block size). A run's flat state is
X = [x (n), x̂ (n), θ̂₀ (1), Θ (K·p)] (rows of X, Θ row-major: fuzzy system q at
2n + 1 + q·p), as in the building blocks (it2exp.fuzzy, it2exp.plants, it2exp.delay,
it2exp.hysteresis), against which each function here is tested to a stated tolerance
(tests/test_engine.py). Lanes never interact: a run's numbers do not depend on its block.

Sums are accumulated in plain left-to-right order; no numpy rounding order is imitated.
"""
from __future__ import annotations

import math

from numba import njit

from ..plugin import kernel_function

# cached on disk (compiled once per machine and version of this file), IEEE
# division (inf/NaN, not ZeroDivisionError: a diverging run must not stop its block), and
# the GIL released, so the runner's threads run blocks in parallel.
jit = njit(cache=True, nogil=True, error_model="numpy", _nrt=False)

# The approximator and delay kinds the loop implements (engine.py chooses them from the
# Python objects; an unknown one is refused there).
IT2_EXACT, IT2_NIE_TAN, TYPE1 = 0, 1, 2
NO_DELAY, CONSTANT_DELAY, SINUSOIDAL_ABS, SINUSOIDAL_CLIP = 0, 1, 2, 3


# ===================================================================== the fuzzy systems


@jit
def firing(kind, log_domain, x, row, centres, delta, sigma, lower, upper, shift):
    """Firing interval (17)–(19) of the M rules at x[row:row + n] (product t-norm), into
    lower, upper (M, L); type-1 firing (delta unused) into both. log_domain (errata 11,
    errata.firing=log_sum_exp): every log-firing less the lane's largest upper one, so the
    largest upper firing is 1 and ξ = f / Σ f, unchanged in exact arithmetic, keeps its
    precision far from every centre; a lane with no finite log-firing (x infinite) is not
    shifted. All-zero firing becomes unit firing (ξ = 1/M, it2exp.fuzzy.typereduce's
    convention). shift: (L,) scratch, the subtracted log-firing."""
    M, n = centres.shape
    L = x.shape[1]
    for i in range(M):  # lower, upper ← Σ_k ((|x_k − c_ik| ± δ)/σ)², −2 × the log-firing
        for l in range(L):
            lower[i, l] = 0.0
            upper[i, l] = 0.0
        for k in range(n):
            c, d, s = centres[i, k], delta[i, k], 1.0 / sigma[i, k]
            for l in range(L):
                distance = abs(x[row + k, l] - c)
                far = (distance + d) * s  # lower MF: the farther of the two Gaussians (Fig. 2)
                near = distance * s if kind == TYPE1 else max(distance - d, 0.0) * s  # upper MF: 1 on [c − δ, c + δ]
                lower[i, l] += far * far
                upper[i, l] += near * near
    for l in range(L):
        shift[l] = -math.inf if log_domain else 0.0
    if log_domain:
        for i in range(M):
            for l in range(L):
                shift[l] = max(shift[l], -0.5 * upper[i, l])
        for l in range(L):
            shift[l] = shift[l] if shift[l] > -math.inf else 0.0  # no rule fires: unit firing below
    for i in range(M):
        for l in range(L):
            upper[i, l] = math.exp(-0.5 * upper[i, l] - shift[l])  # (19)
            lower[i, l] = upper[i, l] if kind == TYPE1 else math.exp(-0.5 * lower[i, l] - shift[l])  # (18)
    for l in range(L):
        total = 0.0
        for i in range(M):
            total += upper[i, l]
        if total == 0.0:
            for i in range(M):
                lower[i, l] = 1.0
                upper[i, l] = 1.0


@jit
def exact_basis(theta, start, sign, lower, upper, xi, out_row, ys, scan, switch):
    """The fuzzy basis of one side of (20)–(23) for one fuzzy system, in every lane.

    y_k = sign·θ_k (θ at rows start … start + M − 1 of `theta`); minimises Σ y f / Σ f over
    the corners f ∈ {f_lower, f_upper}^M. The corner of a threshold t gives f_upper to the
    rules with y_k ≤ t and f_lower to the others; it minimises Σ (y_k − t) f_k, so the
    iteration t ← Σ y f / Σ f over the corner of t (Karnik–Mendel's, i.e. Dinkelbach's for
    this fractional program) reaches the exact minimum from any start, in finitely many
    steps, and stops when t repeats. It starts from `switch` (the previous call's optimum
    in this lane, NaN for none: then the mid-firing average), which is rarely more than one
    step away. ξ = the final corner / its Σ f, into xi[out_row + k] (22)–(23); the optimum
    back into switch. ys: (M, L) and scan: (5, L) scratch."""
    M = lower.shape[0]
    L = lower.shape[1]
    numerator, total, threshold, fired_floor = scan[0], scan[1], scan[2], scan[3]
    for k in range(M):
        for l in range(L):
            ys[k, l] = sign * theta[start + k, l]
    for l in range(L):
        numerator[l] = 0.0
        total[l] = 0.0
        fired_floor[l] = math.inf
    for k in range(M):
        for l in range(L):
            y, middle = ys[k, l], upper[k, l] + lower[k, l]
            numerator[l] += y * middle
            total[l] += middle
            fired_floor[l] = min(fired_floor[l], y) if upper[k, l] > 0.0 else fired_floor[l]
    for l in range(L):
        start_value = switch[l] if switch[l] == switch[l] else numerator[l] / total[l]
        threshold[l] = max(start_value, fired_floor[l])  # at or above a fired rule's y: Σ f > 0
    for iteration in range(M + 2):  # at most M distinct corners improve on each other, plus the check
        for l in range(L):
            numerator[l] = 0.0
            total[l] = 0.0
        for k in range(M):
            y_k, upper_k, lower_k = ys[k], upper[k], lower[k]
            for l in range(L):
                y, f_upper, f_lower = y_k[l], upper_k[l], lower_k[l]  # both loaded: a select, not a branch
                f = f_upper if y <= threshold[l] else f_lower
                numerator[l] += y * f
                total[l] += f
        repeated, final = True, iteration == M + 1
        for l in range(L):
            value = numerator[l] / total[l]  # (20), or −(21) for the right side
            same = value == threshold[l] or value != value  # a NaN lane (a diverging run) is done
            repeated = repeated and same
            switch[l] = value
            threshold[l] = threshold[l] if (same or final) else value  # the corner that `total` sums
        if repeated:
            break
    for k in range(M):
        for l in range(L):
            f_upper, f_lower = upper[k, l], lower[k, l]
            xi[out_row + k, l] = (f_upper if ys[k, l] <= threshold[l] else f_lower) / total[l]  # (22)–(23)


@jit
def approximate(kind, weight, X, x_row, theta_row, K, p, centres, delta, sigma, log_firing, lower, upper,
                values, regressor, ys, scan, switch):
    """The K fuzzy systems y_q = θ_qᵀ ξ_q(x̂) at x̂ = X[x_row:], θ_q = X[theta_row + q·p:]:
    values (K, L) and regressor ξ (K·p, L), (22)–(28).

    IT2 (p = 2M): ξ_q = w [ξ_l; ξ_r] with w = `weight` (1/2 in (24)); an exact reducer gives
    each system its own switch points, Nie–Tan the shared mid-firing basis. Type-1 (p = M):
    ξ = f / Σ f, shared. log_firing: `firing`'s log_domain."""
    M = lower.shape[0]
    L = X.shape[1]
    firing(kind, log_firing, X, x_row, centres, delta, sigma, lower, upper, scan[4])
    for q in range(K):
        base, rows = theta_row + q * p, q * p
        if kind == IT2_EXACT:
            exact_basis(X, base, 1.0, lower, upper, regressor, rows, ys, scan, switch[2 * q])  # (20), (22): left end
            exact_basis(X, base + M, -1.0, lower, upper, regressor, rows + M, ys, scan, switch[2 * q + 1])  # (21), (23): −min of −y_r
        else:
            for l in range(L):
                total = 0.0
                for k in range(M):
                    total += upper[k, l] + lower[k, l]
                for k in range(M):
                    regressor[rows + k, l] = (upper[k, l] + lower[k, l]) / total
            if kind == IT2_NIE_TAN:
                for k in range(M):
                    for l in range(L):
                        regressor[rows + M + k, l] = regressor[rows + k, l]
        for e in range(p):
            if kind != TYPE1:
                for l in range(L):
                    regressor[rows + e, l] *= weight  # (24): w [ξ_l; ξ_r]
        for l in range(L):
            value = 0.0
            for e in range(p):
                value += X[base + e, l] * regressor[rows + e, l]
            values[q, l] = value  # (22)–(24): θᵀ ξ


# ===================================================================== the plug-ins


def hook(fn):
    """A name a kernel function calls and kernel.assemble binds to a plug-in's function."""
    fn.hook = True
    return fn


@hook
def plant_definition(x, k, F, G):
    """The plant's `drift_and_gain(x, k, F, G)` (it2exp.plants.Plant), for one run."""
    raise NotImplementedError("bound by it2exp.compiled.kernel.assemble")


@hook
def plant_regressor(x, k, vr1, vr2, ar1, ar2, Y):
    """The plant's `regressor` (Slotine–Li's Y), for one run."""
    raise NotImplementedError("bound by it2exp.compiled.kernel.assemble")


@hook
def controller_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """The controller's `law` (it2exp.control.plugins.ControllerPlugin), in every lane."""
    raise NotImplementedError("bound by it2exp.compiled.kernel.assemble")


@kernel_function
def plant_lanes(P, x, row, F, G):
    """F(x) (m, L) and G(x) (m, m, L) of (10) at the states x[row:row + n] of every lane, by
    the plant's definition; P: the lanes' coefficient records (L,)."""
    for l in range(x.shape[1]):
        plant_definition(x[row:, l], P[l], F[:, l], G[:, :, l])


# ===================================================================== the controller


@jit
def solve_gain(G, v, regularised, epsilon, u, work):
    """u = [Ĝ + G₀]⁻¹ v per lane, regularised as (ĜᵀĜ + εI)⁻¹ Ĝᵀ v when asked (Remark 3).

    Gaussian elimination with partial pivoting on the (m, m + 1) system in work; a lane
    whose matrix is non-finite or has |det| ≤ 1e-300 gets u = NaN (the run is then marked
    diverged) rather than stopping the block."""
    m = v.shape[0]
    L = v.shape[1]
    for l in range(L):
        for i in range(m):
            for j in range(m):
                if regularised:
                    s = epsilon if i == j else 0.0
                    for r in range(m):
                        s += G[r, i, l] * G[r, j, l]
                    work[i, j] = s
                else:
                    work[i, j] = G[i, j, l]
            if regularised:
                s = 0.0
                for r in range(m):
                    s += G[r, i, l] * v[r, l]
                work[i, m] = s
            else:
                work[i, m] = v[i, l]
        det = 1.0
        for c in range(m):
            pivot = c
            for r in range(c + 1, m):
                if abs(work[r, c]) > abs(work[pivot, c]):
                    pivot = r
            if pivot != c:
                for j in range(m + 1):
                    work[c, j], work[pivot, j] = work[pivot, j], work[c, j]
            det *= work[c, c]
            for r in range(c + 1, m):
                factor = work[r, c] / work[c, c]
                for j in range(c, m + 1):
                    work[r, j] -= factor * work[c, j]
        if not (abs(det) > 1e-300 and math.isfinite(det)):
            for i in range(m):
                u[i, l] = math.nan
            continue
        for i in range(m - 1, -1, -1):
            s = work[i, m]
            for j in range(i + 1, m):
                s -= work[i, j] * u[j, l]
            u[i, l] = s / work[i, i]


@jit
def project(X, dX, start, count, radius, sums):
    """Projection (46)–(47) of the update dX[start:start + count] onto the ball ‖Θ‖ ≤ D
    (Frobenius norm over the block of rows, per lane): on the sphere (up to rounding) an
    outward update loses its radial part, Θ̇ − ⟨Θ, Θ̇⟩ Θ / ‖Θ‖²; inside it is unchanged.
    sums: (2, L) scratch."""
    norm_sq, scale = sums[0], sums[1]
    L = X.shape[1]
    for l in range(L):
        norm_sq[l] = 0.0
        scale[l] = 0.0
    for e in range(start, start + count):
        for l in range(L):
            norm_sq[l] += X[e, l] * X[e, l]
            scale[l] += X[e, l] * dX[e, l]  # ⟨Θ, Θ̇⟩
    threshold = radius * radius * (1.0 - 1e-9)
    active = False
    for l in range(L):
        outward = scale[l]
        on_sphere = norm_sq[l] >= threshold and outward > 0.0
        scale[l] = outward / norm_sq[l] if on_sphere else 0.0
        active = active or on_sphere
    if active:  # inside the ball (the usual case) the update is left as it is
        for e in range(start, start + count):
            for l in range(L):
                dX[e, l] -= scale[l] * X[e, l]


@jit
def clip_to_ball(X, start, count, radius, sums):
    """Rescale lanes with ‖Θ‖ > D onto the sphere: the projected flow keeps ‖Θ‖ ≤ D in
    continuous time, a fixed RK4 step can overshoot it by O(dt²). sums: (2, L) scratch."""
    norm_sq, factor = sums[0], sums[1]
    L = X.shape[1]
    for l in range(L):
        norm_sq[l] = 0.0
    for e in range(start, start + count):
        for l in range(L):
            norm_sq[l] += X[e, l] * X[e, l]
    outside = False
    for l in range(L):
        norm = math.sqrt(norm_sq[l])
        factor[l] = radius / norm if norm > radius else 1.0
        outside = outside or norm > radius
    if outside:
        for e in range(start, start + count):
            for l in range(L):
                X[e, l] *= factor[l]


@kernel_function
def laws(c, X, y_measured, x_d, y_m_r, hold, u_hold, ws, u, dX):
    """The controller at one stage, in every lane: its law (the controller plug-in's `law`)
    puts u into u (u_hold when `hold`), the observer's input term into ws.applied and the
    rates of its adaptive states into dX (θ̂₀'s row 2n is zero unless the law adds to it; a
    law with rows beyond it, Θ or â, sets every one of them); then the observer (29) into
    dX rows n … 2n − 1.

    c: the controller's constants (engine.Controller); y_measured (m, L); x_d (n,),
    y_m_r (m,): the reference; ws: the stage's scratch (engine.Scratch), whose e_y the law
    finds filled with y − Cᵀx̂."""
    n, m = c.n, c.m
    L = X.shape[1]
    e_y = ws.e_y
    for i in range(m):
        for l in range(L):
            e_y[i, l] = y_measured[i, l]
        for a in range(n):
            C_ai = c.C[a, i]
            for l in range(L):
                e_y[i, l] -= C_ai * X[n + a, l]  # y − Cᵀx̂ = Cᵀe, measurable
    for l in range(L):
        dX[2 * n, l] = 0.0
    controller_law(c, X, x_d, y_m_r, hold, u_hold, ws, u, dX)
    observer(c, X, ws.applied, e_y, dX)


@jit
def observer(c, X, applied, e_y, dX):
    """(29): x̂̇ = A x̂ + B·applied + K_O Cᵀe, applied = the law's model of the input
    channel (F̂ + Ĝu − u_r + ½ θ̂₀ Cᵀe for the fuzzy law, 0 for a linear differentiator)."""
    n, m = c.n, c.m
    L = X.shape[1]
    for a in range(n):
        for l in range(L):
            dX[n + a, l] = 0.0
        for b in range(n):
            A_ab = c.A[a, b]
            if A_ab != 0.0:  # A and B are the sparse canonical form (10)
                for l in range(L):
                    dX[n + a, l] += A_ab * X[n + b, l]
        for i in range(m):
            B_ai, K_O_ai = c.B[a, i], c.K_O[a, i]
            for l in range(L):
                dX[n + a, l] += B_ai * applied[i, l] + K_O_ai * e_y[i, l]


# ===================================================================== actuator and delay


@jit
def backlash(alpha, c, b1, v0, w0, v1, out):
    """(5)–(6) along the monotone path v0 → v1 from the accepted sample (v0, ω0), in
    increment form (exactly ω0 when v1 = v0): ω1 = ω0 + c Δ + E ((B₁ − c) sgn Δ / α − (ω0 − c v0)),
    E = 1 − e^{−α|Δ|}, Δ = v1 − v0 (it2exp.hysteresis.step_unchecked)."""
    m, L = v1.shape
    for j in range(m):
        for l in range(L):
            delta = v1[j, l] - v0[j, l]
            grow = -math.expm1(-alpha * abs(delta))
            sign = 1.0 if delta > 0.0 else (-1.0 if delta < 0.0 else (0.0 if delta == 0.0 else math.nan))
            out[j, l] = w0[j, l] + c * delta + grow * ((b1 - c) * sign / alpha - (w0[j, l] - c * v0[j, l]))


@jit
def delay_tau(kind, amplitude, omega, t):
    """τ(t) of it2exp.delay: 0, a constant, or |A sin ωt| / max(A sin ωt, 0) (errata: τ < 0)."""
    if kind == NO_DELAY:
        return 0.0
    if kind == CONSTANT_DELAY:
        return amplitude
    raw = amplitude * math.sin(omega * t)
    if kind == SINUSOIDAL_ABS:
        return abs(raw)
    return max(raw, 0.0)


@jit
def history_query(hx, hv, count, dt, x0, t, out):
    """x(t) from the ring of grid states hx, rates hv (slots, n, L) holding `count` points
    (it2exp.delay.HistoryBuffer): x0 for t ≤ 0, the cubic Hermite interpolant between two
    pushed points, first-order extrapolation past the last one."""
    size, n, L = hx.shape
    if t <= 0.0:
        for a in range(n):
            for l in range(L):
                out[a, l] = x0[a, l]
        return
    last = count - 1
    ahead = t - last * dt
    if ahead >= 0.0:
        slot = last % size
        for a in range(n):
            for l in range(L):
                out[a, l] = hx[slot, a, l] + ahead * hv[slot, a, l]
        return
    k = min(int(t // dt), last - 1)
    s = t / dt - k
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * dt, 3 * s2 - 2 * s3, (s3 - s2) * dt
    a_slot, b_slot = k % size, (k + 1) % size
    for a in range(n):
        for l in range(L):
            out[a, l] = h00 * hx[a_slot, a, l] + h10 * hv[a_slot, a, l] + h01 * hx[b_slot, a, l] + h11 * hv[b_slot, a, l]


# ===================================================================== one RK4 stage


@jit
def copy(source, target):
    """target[:, :] = source, as a loop (a slice assignment may allocate)."""
    for i in range(source.shape[0]):
        for l in range(source.shape[1]):
            target[i, l] = source[i, l]


@kernel_function
def derivative(md, c, lanes, k, t, d_row, stage, X, ws, dX):
    """dX/dt at (t, X) in every lane: the laws, the actuator, then the plant (1), (10).

    md: the run's constants (engine.Model); k: the step (its noise sample is held over it);
    d_row: the row of the tabulated reference and d(t); stage 0 accepts the sample u(t_k)
    into the backlash (ω(0) = w0, errata 7) and, with zoh, u is held at its value."""
    n, m = c.n, c.m
    L = X.shape[1]
    y, y_measured = ws.y, ws.y_measured
    for i in range(m):
        for l in range(L):
            y[i, l] = 0.0
        for a in range(n):
            C_ai = c.C[a, i]
            for l in range(L):
                y[i, l] += C_ai * X[a, l]  # y = Cᵀx
        for l in range(L):
            y_measured[i, l] = y[i, l]
        if md.noise.shape[0] > 0:  # held over the step (tabulated per step and run)
            for l in range(L):
                y_measured[i, l] += md.noise[k, lanes[l], i]
    x_d, y_m_r = md.reference[d_row, :n], md.reference[d_row, n:]
    laws(c, X, y_measured, x_d, y_m_r, md.zoh and stage > 0, ws.u_hold, ws, ws.u, dX)
    u, w = ws.u, ws.w
    if md.hysteresis:
        if stage == 0 and k == 0:
            for j in range(m):
                for l in range(L):
                    w[j, l] = md.w0
        else:
            backlash(md.alpha, md.c, md.b1, ws.v_last, ws.w_last, u, w)
        if stage == 0:
            copy(u, ws.v_last)
            copy(w, ws.w_last)
    else:
        copy(u, w)
    F, G = ws.F, ws.G
    plant_lanes(ws.plant_P, X, 0, F, G)
    if md.delayed_any:  # (67): f_i at x(t − τ(t)) on the delayed channels, G at x(t)
        history_query(ws.history_x, ws.history_v, ws.history_count[0], md.dt, ws.x0,
                      t - delay_tau(md.delay_kind, md.delay_amplitude, md.delay_omega, t), ws.x_delayed)
        plant_lanes(ws.plant_P, ws.x_delayed, 0, ws.F_delayed, ws.G_delayed)
        for i in range(m):
            if md.delayed[i]:
                for l in range(L):
                    F[i, l] = ws.F_delayed[i, l]
    for a in range(n - 1):  # chains of integrators; each block's last state is set below
        for l in range(L):
            dX[a, l] = X[a + 1, l]
    for i in range(m):
        end = md.block_ends[i]
        for l in range(L):
            dX[end, l] = F[i, l]
        for j in range(m):
            for l in range(L):
                dX[end, l] += G[i, j, l] * w[j, l]  # (10): f_i + Σ_j g_ij ω_j
        if md.disturbance.shape[0] > 0:
            for l in range(L):
                dX[end, l] -= md.disturbance[d_row, lanes[l], i]  # (1): − d_i


# ===================================================================== the step loop


@kernel_function
def record(c, j, X, ws, trace):
    """Record j of every lane into trace[j] (records, rows, L; rows y, u, ω, x, x̂, θ̂₀, ‖Θ₁‖, ‖Θ₂‖)."""
    n, m, p = c.n, c.m, c.p
    L = X.shape[1]
    Theta = 2 * n + 1
    for i in range(m):
        for l in range(L):
            trace[j, i, l] = ws.y[i, l]
            trace[j, m + i, l] = ws.u[i, l]
            trace[j, 2 * m + i, l] = ws.w[i, l]
    for a in range(2 * n + 1):
        for l in range(L):
            trace[j, 3 * m + a, l] = X[a, l]
    for l in range(L):
        first, second = 0.0, 0.0
        for e in range(c.split):
            first += X[Theta + e, l] * X[Theta + e, l]
        for e in range(c.split, c.K * p):
            second += X[Theta + e, l] * X[Theta + e, l]
        trace[j, 3 * m + 2 * n + 1, l] = math.sqrt(first)
        trace[j, 3 * m + 2 * n + 2, l] = math.sqrt(second)


@jit
def integrate_errors(md, c, k, alive, ws):
    """IAE_i += w_k |y_i − y_m,i| and IAU_i += w_k |u_i| at step k in every running lane, the
    trapezoid rule on the simulation grid (w = dt/2 at the ends, dt between), whatever is
    recorded (metrics of Sec. 5.4; ws.integrals rows IAE_1 … IAE_m, IAU_1 … IAU_m)."""
    m = c.m
    L = ws.y.shape[1]
    weight = 0.5 * md.dt if (k == 0 or k == md.n_steps) else md.dt
    for i in range(m):
        y_m = md.reference[3 * k, md.outputs[i]]  # y_m,i(t_k), the output's entry of x_d
        for l in range(L):
            if alive[l]:
                ws.integrals[i, l] += weight * abs(ws.y[i, l] - y_m)
                ws.integrals[m + i, l] += weight * abs(ws.u[i, l])


@kernel_function
def run_block(md, c, lanes, X, ws, trace, alive, diverged_time, k_start, k_end):
    """Steps k_start … k_end − 1 of the block's runs (X: their packed states (size, L), updated
    in place; k_end = md.n_steps + 1 takes the last record) of classical RK4, the control
    law evaluated at every stage. Everything a step carries to the next is in X and ws, so
    consecutive calls compute what one call over all steps computes.

    After each step Θ is clipped to the balls (46)–(47); a lane whose state turns
    non-finite or leaves md.divergence_bound is frozen at its last state, marked diverged
    at t + dt (alive[l] = False, diverged_time[l]) and no longer recorded (trace comes
    filled with NaN). Returns the number of lanes still running (0 once all have stopped)."""
    n, p = c.n, c.p
    size, L = X.shape
    dt = md.dt
    Theta = 2 * n + 1
    F, X_stage, X_new = ws.stages, ws.X_stage, ws.X_new
    running = L
    for k in range(k_start, k_end):
        t = k * dt
        derivative(md, c, lanes, k, t, 3 * k, 0, X, ws, F[0])
        if md.delayed_any:  # the history's grid point t_k: (x, ẋ) of stage 0
            slot = ws.history_count[0] % ws.history_x.shape[0]
            for a in range(n):
                for l in range(L):
                    ws.history_x[slot, a, l] = X[a, l]
                    ws.history_v[slot, a, l] = F[0, a, l]
            ws.history_count[0] += 1
        integrate_errors(md, c, k, alive, ws)
        if k % md.record_every == 0:
            j = k // md.record_every
            record(c, j, X, ws, trace)
            for l in range(L):
                if not alive[l]:
                    trace[j, :, l] = math.nan
        if k == md.n_steps:
            break
        copy(ws.u, ws.u_hold)
        for stage in range(1, 4):  # classical RK4: t + dt/2, t + dt/2, t + dt
            h = dt if stage == 3 else 0.5 * dt
            for a in range(size):
                for l in range(L):
                    X_stage[a, l] = X[a, l] + h * F[stage - 1, a, l]
            derivative(md, c, lanes, k, t + h, 3 * k + (2 if stage == 3 else 1), stage, X_stage, ws, F[stage])
        for a in range(size):
            for l in range(L):
                X_new[a, l] = X[a, l] + dt / 6.0 * (F[0, a, l] + 2.0 * F[1, a, l] + 2.0 * F[2, a, l] + F[3, a, l])
        clip_to_ball(X_new, Theta, c.split, c.D1, ws.scan)
        clip_to_ball(X_new, Theta + c.split, c.K * p - c.split, c.D2, ws.scan)
        running = 0
        for l in range(L):
            if alive[l]:
                ok = True
                for a in range(size):
                    value = X_new[a, l]
                    ok = ok and math.isfinite(value) and abs(value) <= md.divergence_bound
                if ok:
                    for a in range(size):
                        X[a, l] = X_new[a, l]
                    running += 1
                else:
                    alive[l] = False
                    diverged_time[l] = t + dt
        if running == 0:  # the records not reached keep their NaN
            break
    return running
