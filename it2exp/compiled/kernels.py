"""Numba kernels of the compiled engine: it2exp.sim.simulate for one run at a time.

Every kernel mirrors a numpy function of the reference (named in its docstring) operation
for operation, in numpy's order, so the two agree to the bit, not merely to truncation
error: with the paper's tied initial consequents the switch point the type reducer picks
decides the adaptation, and loops near divergence amplify any last-bit difference. The
kernels live in one module because numba's on-disk cache is keyed on the source file of
each cached function, not on those of the functions it calls.

1. numpy's arithmetic. `np_sum`: ``np.sum`` over a contiguous axis (pairwise summation:
   sequential below 8 terms, eight accumulators up to 128, halving above; added to the
   identity 0). `einsum_dot`, `einsum_total`: ``np.einsum("...i,...i->...")`` and
   ``("...i->...")`` on contiguous rows (two float64 lanes at numpy's baseline: even and
   odd terms in separate accumulators, four vectors per unrolled step; exact below 8192
   terms, numpy's buffer size). `lu_factor`, `lu_solve`: ``np.linalg.solve``, i.e. LAPACK
   dgesv as OpenBLAS computes it for one right-hand side (left-looking getf2 with partial
   pivoting, multipliers formed with the pivot's reciprocal, triangular solves whose
   updates are fused multiply-adds); `gain_is_invertible`: the ``|det| > 1e-300`` test of
   `Controller.solve_gain` with numpy's det = sign·exp(Σ log|u_ii|). The NaN rules of
   np.maximum and np.sign. exp, expm1 and power are numpy's own (SIMD) inner loops, called
   through their addresses (`numpy_unary`, `numpy_cube`): they differ from the C library's
   in the last bit for a few per cent of arguments. sin, cos, log and sqrt are the C
   library's, as numpy's float64 loops are.
2. The fuzzy approximators of it2exp.fuzzy, (17)-(28), for one state (`evaluate`), or for
   each state of a batch (`evaluate_batch`, behind engine.evaluate_compiled); and EIASC
   for a batch of interval weighted averages (`eiasc_batch`, behind engine.eiasc_compiled).
3. F(x), G(x) of every plant of it2exp.plants, from packed parameters (plants.py).
4. The closed loop. `run` integrates one run exactly as `simulate` integrates each row of
   its batch: RK4 with the control law at every stage (or held over the step, zoh), the
   backlash accepted at each grid sample, the history buffer pushed at stage 1, the
   projection clipping after each step, divergence freezing and recording. `run_all`
   runs a batch one run after the other; runs do not interact, so a batch gives every run
   the bits it gets alone. No numba threads: parallelism over runs comes from the runner's
   processes (a prange over runs on 2 threads gave the runs/s of 2 processes), so
   NUMBA_NUM_THREADS needs no setting.

`md` (a `Model`, built by engine.py) holds the batch's constants and `out` (`Outputs`) the
traces. The flat state of a run is X = [x (n), x̂ (n), θ̂₀, Θ (K·p)] as in sim._Layout, Θ
row-major (row i is the fuzzy system i of (27)-(28)). The hot path reads arrays at offsets,
copies with loops (a numba slice assignment may allocate) and runs without reference
counting (see `kernel`).
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import types
from numba.extending import intrinsic

# Every kernel is cached on disk and divides by zero as IEEE (and numpy) do: inf or NaN,
# not Python's ZeroDivisionError. The hot-path kernels run without numba's reference
# counting (the internal option _nrt=False, inherited by every kernel they call that does
# not set it): with it, the atomic increments and decrements of array references took
# over half the run time. They therefore never allocate; `allocating` kernels (the
# per-run set-up, and sums of more than 128 terms) switch it back on.
kernel = njit(cache=True, error_model="numpy", _nrt=False)
allocating = njit(cache=True, error_model="numpy", _nrt=True)
# The kernels that take the Model or a Workspace, and the small helpers of the step, are
# inlined into their callers (numba's IR inlining; the arithmetic is unchanged): numba
# passes a tuple argument member by member, and those hundreds of scalars per call cost
# more than the work in them (a case-3 run: ~40 ms called, ~18 ms inlined). Each is
# inlined at one call site where it can (one loop over the RK4 stages, one over the two
# sides of the type reduction), which keeps the cold compile near 100 s.
inlined = njit(cache=True, error_model="numpy", _nrt=False, inline="always")


@intrinsic
def fma(typingctx, a, b, c):
    """a·b + c rounded once (LLVM's llvm.fma), as OpenBLAS's AXPY kernels compute it."""
    signature = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, sig, args):
        double = ir.DoubleType()
        function = builder.module.declare_intrinsic("llvm.fma", [double], ir.FunctionType(double, [double] * 3))
        return builder.call(function, args)

    return signature, codegen


EXP, EXPM1, POWER = 0, 1, 2  # rows of Model.loops: numpy's float64 inner loops (function, data)


@intrinsic
def _call_ufunc_loop(typingctx, function, args, dimensions, steps, data):
    """loop(args, dimensions, steps, data) for the ufunc inner loop at address `function`
    (numpy's PyUFuncGenericFunction); every argument is an address."""
    signature = types.void(types.intp, types.intp, types.intp, types.intp, types.intp)

    def codegen(context, builder, sig, llargs):
        bytes_, counts = ir.IntType(8).as_pointer(), ir.IntType(64).as_pointer()
        loop_type = ir.FunctionType(ir.VoidType(), [bytes_.as_pointer(), counts, counts, bytes_])
        loop = builder.inttoptr(llargs[0], loop_type.as_pointer())
        builder.call(loop, [builder.inttoptr(llargs[1], bytes_.as_pointer()), builder.inttoptr(llargs[2], counts),
                            builder.inttoptr(llargs[3], counts), builder.inttoptr(llargs[4], bytes_)])
        return context.get_dummy_value()

    return signature, codegen


@kernel
def _numpy_loop(loops, which, count, scratch):
    """numpy's loop `which` over `count` elements; scratch (int64, 8): the operands' addresses
    in [0:3], their strides in [4:7] ([3] receives the count)."""
    scratch[3] = count
    base = scratch.ctypes.data
    _call_ufunc_loop(loops[which, 0], base, base + 24, base + 32, loops[which, 1])


@inlined
def numpy_unary(loops, which, a, start, count, scratch):
    """numpy's exp or expm1 (which = EXP, EXPM1) of a[start:start + count], in place,
    contiguous like the reference's arrays."""
    address = a.ctypes.data + 8 * start
    scratch[0], scratch[1], scratch[4], scratch[5] = address, address, 8, 8
    _numpy_loop(loops, which, count, scratch)


@kernel
def numpy_cube(loops, value, values, scratch):
    """value**3 as numpy's power computes it (values: float64 scratch of 3)."""
    values[0], values[1] = value, 3.0
    base = values.ctypes.data
    scratch[0], scratch[1], scratch[2], scratch[4], scratch[5], scratch[6] = base, base + 8, base + 16, 8, 0, 8
    _numpy_loop(loops, POWER, 1, scratch)
    return values[2]


@kernel
def _pairwise_block(a, start, count):
    """numpy's pairwise_sum of a[start:start + count] for count ≤ 128 (no halving)."""
    if count < 8:
        total = -0.0
        for i in range(start, start + count):
            total += a[i]
        return total
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    while i < count - count % 8:
        j = start + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < count:
        total += a[start + i]
        i += 1
    return total


@allocating
def _pairwise_halves(a, start, count):
    """numpy's pairwise_sum above 128 terms: the sum of the two halves (the first a multiple
    of 8 long), each summed the same way. The recursion runs on an explicit stack (numba
    cannot cache a self-recursive function)."""
    depth_limit = 64
    starts, counts = np.empty(depth_limit, np.int64), np.empty(depth_limit, np.int64)
    states, lefts = np.zeros(depth_limit, np.int64), np.empty(depth_limit)  # state: halves summed so far
    depth, starts[0], counts[0] = 0, start, count
    returned = 0.0
    while depth >= 0:
        s, c = starts[depth], counts[depth]
        if c <= 128:
            returned = _pairwise_block(a, s, c)
            depth -= 1
            continue
        half = c // 2 - (c // 2) % 8
        if states[depth] == 2:
            returned = lefts[depth] + returned
            depth -= 1
            continue
        if states[depth] == 1:
            lefts[depth] = returned
        states[depth] += 1
        first = states[depth] == 1
        depth += 1
        starts[depth], counts[depth], states[depth] = (s, half, 0) if first else (s + half, c - half, 0)
    return returned


@kernel
def np_sum(a, count):
    """np.sum of a[:count] (a contiguous 1-D array)."""
    return 0.0 + (_pairwise_block(a, 0, count) if count <= 128 else _pairwise_halves(a, 0, count))


@inlined
def einsum_dot(a, a_start, b, b_start, n):
    """np.einsum("...i,...i->...") of the contiguous rows a[a_start:a_start + n], b[b_start:
    b_start + n]: Σ a_i b_i in numpy's lane order."""
    even = odd = 0.0
    i = 0
    while n - i >= 8:  # four two-lane vectors per step, folded in from the last one
        a0, b0 = a_start + i, b_start + i
        even = a[a0] * b[b0] + (a[a0 + 2] * b[b0 + 2] + (a[a0 + 4] * b[b0 + 4] + (a[a0 + 6] * b[b0 + 6] + even)))
        odd = a[a0 + 1] * b[b0 + 1] + (a[a0 + 3] * b[b0 + 3] + (a[a0 + 5] * b[b0 + 5] + (a[a0 + 7] * b[b0 + 7] + odd)))
        i += 8
    while i < n:
        even = a[a_start + i] * b[b_start + i] + even
        if i + 1 < n:
            odd = a[a_start + i + 1] * b[b_start + i + 1] + odd
        i += 2
    return 0.0 + (even + odd)


@inlined
def einsum_total(a, start, n):
    """np.einsum("...i->...") of the contiguous row a[start:start + n]: Σ a_i in numpy's lane order."""
    even = odd = 0.0
    i = 0
    while n - i >= 8:
        a0 = start + i
        even = ((a[a0] + a[a0 + 2]) + (a[a0 + 4] + a[a0 + 6])) + even
        odd = ((a[a0 + 1] + a[a0 + 3]) + (a[a0 + 5] + a[a0 + 7])) + odd
        i += 8
    while i < n:
        even = a[start + i] + even
        if i + 1 < n:
            odd = a[start + i + 1] + odd
        i += 2
    return 0.0 + (even + odd)


@kernel
def maximum(a, b):
    """np.maximum: NaN if either is NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return a if a >= b else b


@kernel
def sign(a):
    """np.sign: −1, 0 or 1, NaN for NaN."""
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    if a == 0.0:
        return 0.0
    return math.nan


@kernel
def all_finite(a):
    for value in a.flat:
        if not math.isfinite(value):
            return False
    return True


@inlined
def lu_factor(a, pivots):
    """In-place LU with partial pivoting of the (m, m) matrix a, as OpenBLAS's getf2.

    Left-looking: column j gets the earlier interchanges and updates, then its pivot (the
    first largest |a_ij|, i ≥ j); rows are swapped in columns 0..j and the multipliers are
    scaled by the pivot's reciprocal. Returns False if a pivot is exactly zero (LAPACK's
    info > 0), True otherwise.
    """
    m = a.shape[0]
    regular = True
    for j in range(m):
        for i in range(j):
            p = pivots[i]
            if p != i:
                a[i, j], a[p, j] = a[p, j], a[i, j]
        for i in range(1, j):  # unit-lower solve for the upper part of column j
            dot = 0.0
            for c in range(i):
                dot += a[i, c] * a[c, j]
            a[i, j] -= dot
        for i in range(j, m):  # the rest of column j minus L·(its upper part)
            dot = 0.0
            for c in range(j):
                dot += a[i, c] * a[c, j]
            a[i, j] = a[i, j] - dot
        p = j
        for i in range(j + 1, m):
            if abs(a[i, j]) > abs(a[p, j]):
                p = i
        pivots[j] = p
        if a[p, j] == 0.0:
            regular = False
            continue
        reciprocal = 1.0 / a[p, j]
        if p != j:
            for c in range(j + 1):
                a[j, c], a[p, c] = a[p, c], a[j, c]
        for i in range(j + 1, m):
            a[i, j] *= reciprocal
    return regular


@inlined
def lu_solve(a, pivots, b):
    """Solve (LU) x = P b in place in b, as OpenBLAS's getrs for one right-hand side."""
    m = a.shape[0]
    for i in range(m):
        p = pivots[i]
        if p != i:
            b[i], b[p] = b[p], b[i]
    for i in range(m):  # unit lower triangular, AXPY updates
        for r in range(i + 1, m):
            b[r] = fma(-b[i], a[r, i], b[r])
    for i in range(m - 1, -1, -1):  # upper triangular
        b[i] = b[i] / a[i, i]
        for r in range(i):
            b[r] = fma(-b[i], a[r, i], b[r])


@inlined
def gain_is_invertible(lu, regular):
    """|det| > 1e-300 with det from the LU factors as numpy forms it (sign·exp(Σ log|u_ii|))."""
    if not regular:
        return False
    log_det = 0.0
    for i in range(lu.shape[0]):
        log_det += math.log(abs(lu[i, i]))
    return math.exp(log_det) > 1e-300


# ======================================================================================
# 2. Fuzzy approximators
# ======================================================================================

IT2_EXACT, IT2_NIE_TAN, TYPE1 = 0, 1, 2


@inlined
def firing_interval(x, x_start, centres, delta, sigma, lower, upper, terms_lower, terms_upper, loops, scratch):
    """RuleBase._firing_interval at x[x_start:x_start + n], (17)-(19): product t-norm as exp
    of a sum of log MFs."""
    n_rules, n = centres.shape
    for r in range(n_rules):
        for k in range(n):
            distance = abs(x[x_start + k] - centres[r, k])
            z_lower = (distance + delta[r, k]) / sigma[r, k]  # the farther Gaussian (Fig. 2)
            terms_lower[k] = -0.5 * (z_lower * z_lower)
            z_upper = maximum(distance - delta[r, k], 0.0) / sigma[r, k]  # 1 inside [c − δ, c + δ]
            terms_upper[k] = -0.5 * (z_upper * z_upper)
        lower[r] = einsum_total(terms_lower, 0, n)  # log of (18)
        upper[r] = einsum_total(terms_upper, 0, n)  # log of (19)
    numpy_unary(loops, EXP, lower, 0, n_rules, scratch)
    numpy_unary(loops, EXP, upper, 0, n_rules, scratch)


@inlined
def firing_type1(x, x_start, centres, sigma, firing, terms, loops, scratch):
    """RuleBase._firing_type1 at x[x_start:x_start + n]: product of the Gaussians at the centres."""
    n_rules, n = centres.shape
    for r in range(n_rules):
        for k in range(n):
            z = abs(x[x_start + k] - centres[r, k]) / sigma[r, k]
            terms[k] = -0.5 * (z * z)
        firing[r] = einsum_total(terms, 0, n)
    numpy_unary(loops, EXP, firing, 0, n_rules, scratch)


@inlined
def uniform_if_unfired(lower, upper):
    """typereduce._uniform_if_unfired: an all-zero firing becomes unit firing (ξ = 1/M)."""
    for r in range(upper.size):
        if upper[r] != 0.0:  # NaN counts as fired, as in ndarray.any
            return
    for r in range(upper.size):
        lower[r] = 1.0
        upper[r] = 1.0


@kernel
def _complex_less(a_real, a_imag, b_real, b_imag):
    """numpy's order of complex numbers (real part, then imaginary part; NaNs last)."""
    if a_real < b_real:
        return a_imag == a_imag or b_imag != b_imag
    if a_real > b_real:
        return b_imag != b_imag and a_imag == a_imag
    if a_real == b_real or (a_real != a_real and b_real != b_real):
        return a_imag < b_imag or (b_imag != b_imag and a_imag == a_imag)
    return b_real != b_real


@inlined
def sort_with(y, width, order):
    """typereduce._sorted_with as a permutation: `order` lists the rules in ascending y + i·width.

    Insertion sort from the previous order (the consequents move little between calls, so
    it is nearly sorted). Rules with equal (y, width) are interchangeable: any order of them
    gives the reference's sorted values.
    """
    for r in range(1, order.size):
        current = order[r]
        y_current, width_current = y[current], width[current]
        j = r
        while j > 0:
            before = order[j - 1]
            if not _complex_less(y_current, width_current, y[before], width[before]):
                break
            order[j] = before
            j -= 1
        order[j] = current


@inlined
def exact_side(y, lower, upper, width, lower_total, order, xi):
    """One side of typereduce._basis(exact=True), (20)/(22): ξ of the minimising corner.

    typereduce._exhaustive_min: running sums over the rules in ascending y from the
    all-lower corner; a switch point is a candidate only where a group of tied y ends, the
    first strict minimum wins. Then _corner: f_upper where y ≤ the threshold, f_lower
    elsewhere, divided by that corner's Σf. order: this side's permutation (kept sorted).
    """
    n_rules = y.size
    numerator, denominator = einsum_dot(y, 0, lower, 0, n_rules), lower_total
    sort_with(y, width, order)
    value, threshold, den = math.inf, math.nan, math.nan
    rule = order[0]
    for k in range(n_rules):
        numerator = numerator + y[rule] * width[rule]
        denominator = denominator + width[rule]
        following = order[k + 1] if k + 1 < n_rules else rule
        if k + 1 == n_rules or y[rule] < y[following]:  # the end of a group of tied y
            candidate = numerator / denominator
            if candidate < value:
                value, threshold, den = candidate, y[rule], denominator
        rule = following
    for r in range(n_rules):
        xi[r] = (upper[r] if y[r] <= threshold else lower[r]) / den  # (22)-(23)


EIASC_LANES = 32  # rows advanced together by eiasc_batch (measured: 32 beats 8 and 16)


@allocating
def eiasc_batch(y, lower, upper, out):
    """typereduce._eiasc_min for every row: y (R·M,) the rows of the stacked sides (side-major,
    as typereduce._sides stacks them), lower, upper (N·M,) the firing rows, row i of y using
    firing row i mod N; into out (R,)."""
    M = y.size // out.size
    L = EIASC_LANES
    _eiasc_rows(y, lower, upper, out, np.empty((M, L)), np.empty((M, L)), np.empty(L), np.empty(L), np.empty(L),
                np.empty(L))


@kernel
def _eiasc_rows(y, lower, upper, out, ys, width, a, b, value, found):
    """EIASC (Wu & Nie 2011) on blocks of L rows in lockstep, lane index innermost, so that
    no step branches on a row's data (random rows would mispredict every branch).

    Per row, as typereduce._eiasc_min: a = Σ y f_lower and b = Σ f_lower (numpy's einsum
    order), the rules sorted by (y, width) (numpy's complex order: an odd-even transposition
    network of compare-exchanges; equal pairs are interchangeable), then a += y_k w_k,
    b += w_k in that order, and the result is a/b at the first k where b > 0 and a/b is at
    or below the next rule's y (or k is the last rule). The later k are computed and not
    used. Padding lanes of the last block repeat its first row."""
    M, L = ys.shape
    R, N = out.size, lower.size // M
    for base in range(0, R, L):
        lanes = min(L, R - base)
        for lane in range(L):
            row = base + lane if lane < lanes else base
            start, firing = row * M, (row % N) * M
            for r in range(M):
                ys[r, lane] = y[start + r]
                width[r, lane] = upper[firing + r] - lower[firing + r]
            a[lane] = einsum_dot(y, start, lower, firing, M)
            b[lane] = einsum_total(lower, firing, M)
            value[lane] = 0.0
            found[lane] = 0.0
        for sweep in range(M):
            for j in range(sweep & 1, M - 1, 2):
                for lane in range(L):
                    y0, w0, y1, w1 = ys[j, lane], width[j, lane], ys[j + 1, lane], width[j + 1, lane]
                    swap = (y1 < y0) | ((y1 == y0) & (w1 < w0))
                    ys[j, lane] = y1 if swap else y0
                    ys[j + 1, lane] = y0 if swap else y1
                    width[j, lane] = w1 if swap else w0
                    width[j + 1, lane] = w0 if swap else w1
        for k in range(M):
            last = k + 1 == M
            following = k if last else k + 1
            for lane in range(L):
                a_k, b_k = a[lane] + ys[k, lane] * width[k, lane], b[lane] + width[k, lane]
                a[lane], b[lane] = a_k, b_k
                average = a_k / b_k
                stop = (b_k > 0) & ((average <= ys[following, lane]) | last) & (found[lane] == 0.0)
                value[lane] = average if stop else value[lane]
                found[lane] = 1.0 if stop else found[lane]
        for lane in range(lanes):
            out[base + lane] = value[lane]


@inlined
def normalised(f, xi):
    """typereduce._normalised: ξ = f / Σf."""
    total = einsum_total(f, 0, f.size)
    for r in range(f.size):
        xi[r] = f[r] / total


@inlined
def evaluate(kind, weight, x, x_start, theta, theta_start, centres, delta, sigma, values, regressor, ws, loops):
    """IT2Approximator.evaluate / Type1Approximator.evaluate at one state, (22)-(28).

    The state is x[x_start:x_start + n], the K parameter rows θ_i = theta[theta_start + i p:
    theta_start + (i + 1) p]; fills values (K,) and regressor (K, p). ws: a
    FuzzyWorkspace (firing, sorting and basis scratch; its orders persist between calls);
    loops: Model.loops.
    """
    n_rules = centres.shape[0]
    K, p = regressor.shape
    if kind == TYPE1:
        firing_type1(x, x_start, centres, sigma, ws.upper, ws.terms_upper, loops, ws.loop_scratch)
        uniform_if_unfired(ws.upper, ws.upper)
        normalised(ws.upper, ws.xi_left)
        for i in range(K):
            for r in range(n_rules):
                regressor[i, r] = ws.xi_left[r]
            values[i] = einsum_dot(theta, theta_start + i * p, ws.xi_left, 0, n_rules)
        return
    firing_interval(x, x_start, centres, delta, sigma, ws.lower, ws.upper, ws.terms_lower, ws.terms_upper, loops,
                    ws.loop_scratch)
    uniform_if_unfired(ws.lower, ws.upper)
    lower_total = einsum_total(ws.lower, 0, n_rules)
    if kind == IT2_NIE_TAN:
        for r in range(n_rules):
            ws.width[r] = 0.5 * (ws.lower[r] + ws.upper[r])  # the mid firing
        normalised(ws.width, ws.xi_left)
        for r in range(n_rules):
            ws.xi_right[r] = ws.xi_left[r]
    else:
        for r in range(n_rules):
            ws.width[r] = ws.upper[r] - ws.lower[r]
    for i in range(K):
        left, right = theta_start + i * p, theta_start + i * p + n_rules
        if kind == IT2_EXACT:
            for side in range(2):  # one call site: the inlined exact_side is not duplicated
                start, sign = (left, 1.0) if side == 0 else (right, -1.0)
                for r in range(n_rules):
                    ws.y[r] = sign * theta[start + r]  # θ_l, then −θ_r (exact: a product with ±1)
                # (20), (22) for θ_l; (21), (23) for θ_r
                exact_side(ws.y, ws.lower, ws.upper, ws.width, lower_total, ws.orders[i, side],
                           ws.xi_left if side == 0 else ws.xi_right)
        # (24): y = w (θ_lᵀ ξ_l + θ_rᵀ ξ_r), regressor w [ξ_l; ξ_r]
        values[i] = weight * (einsum_dot(theta, left, ws.xi_left, 0, n_rules)
                              + einsum_dot(theta, right, ws.xi_right, 0, n_rules))
        for r in range(n_rules):
            regressor[i, r] = weight * ws.xi_left[r]
            regressor[i, n_rules + r] = weight * ws.xi_right[r]


# ======================================================================================
# 3. Plants
# ======================================================================================

ROBOT2DOF, ROBOT2DOF_VERTICAL, INVERTED_PENDULUM, BELT_MASS = 0, 1, 2, 3


@inlined
def _arm(p, x, F, G, vertical):
    """Robot2Dof (64)-(66) (vertical: plus gravity): G = M⁻¹, F = sign · M⁻¹ (C q̇ [+ g(q)]).

    p: the parameter row, x: (q_1, q̇_1, q_2, q̇_2)."""
    a1, a2, a3, a4, drift_sign = p[0], p[1], p[2], p[3], p[4]
    cos2, sin2 = math.cos(x[2]), math.sin(x[2])
    m11 = a1 + 2.0 * a3 * cos2 + 2.0 * a4 * sin2  # (64): M_11
    m12 = a2 + a3 * cos2 + a4 * sin2  # M_12 = M_21
    det = m11 * a2 - m12 * m12  # plants.base.inverse_2x2
    G[0, 0], G[0, 1] = a2 / det, -m12 / det  # (65): G = M⁻¹
    G[1, 0], G[1, 1] = -m12 / det, m11 / det
    h = a3 * sin2 - a4 * cos2
    dq1, dq2 = x[1], x[3]
    force0 = -h * dq2 * dq1 + -h * (dq1 + dq2) * dq2  # C(q, q̇) q̇ of (64)
    force1 = h * dq1 * dq1 + 0.0 * dq2
    if vertical:  # g(q) of Robot2DofVertical._gravity
        load = p[6] * math.cos(x[0] + x[2] - p[7])
        force0 = force0 + (p[5] * math.cos(x[0]) + load)
        force1 = force1 + load
    F[0] = drift_sign * (G[0, 0] * force0 + G[0, 1] * force1)  # (64): F = −M⁻¹ C q̇
    F[1] = drift_sign * (G[1, 0] * force0 + G[1, 1] * force1)


@kernel
def _pendulum(p, x, F, G):
    """InvertedPendulum (Wang 1994): p = (g, m, l, m_c + m, m l)."""
    g, m, l, total_mass, ml = p[0], p[1], p[2], p[3], p[4]
    cos0, sin0, omega = math.cos(x[0]), math.sin(x[0]), x[1]
    denominator = l * (4.0 / 3.0 - m * (cos0 * cos0) / total_mass)
    numerator = g * sin0 - ml * (omega * omega) * cos0 * sin0 / total_mass
    F[0] = numerator / denominator
    G[0, 0] = cos0 / total_mass / denominator


@kernel
def _belt_mass(p, x, F, G, loops, scratch, values):
    """BeltMass: p = (b_c, b_b, m_b, k, k_3, m_s, then G's entries 1/m_b, −1/m_b, 1/m_s)."""
    b_c, b_b, m_b, k, k3, m_s = p[0], p[1], p[2], p[3], p[4], p[5]
    v, pos, vel = x[0], x[1], x[2]
    coupling = b_c * (v - vel)
    F[0] = (-b_b * v - coupling) / m_b
    F[1] = (-k * pos - k3 * numpy_cube(loops, pos, values, scratch) + coupling) / m_s
    G[0, 0], G[0, 1] = p[6], p[7]
    G[1, 0], G[1, 1] = 0.0, p[8]


@inlined
def drift_and_gain(kind, parameters, row, x, x_start, F, G, loops, scratch, values):
    """F(x) (m,) and G(x) (m, m) of plant `kind` with the parameters parameters[row], at the
    state x[x_start:x_start + n], into F and G (loops, scratch, values: for numpy_cube)."""
    p, state = parameters[row], x[x_start:]
    if kind == ROBOT2DOF:
        _arm(p, state, F, G, False)
    elif kind == ROBOT2DOF_VERTICAL:
        _arm(p, state, F, G, True)
    elif kind == INVERTED_PENDULUM:
        _pendulum(p, state, F, G)
    else:
        _belt_mass(p, state, F, G, loops, scratch, values)


# ======================================================================================
# 4. The closed loop
# ======================================================================================

Model = namedtuple("Model", (
    # sizes and integrator
    "n", "m", "K", "p", "dt", "n_steps", "record_every", "zoh", "divergence_bound",
    # plant: kernel id, (N, P) parameters, last state of each block, delayed drift channels
    "plant_kind", "plant_parameters", "block_ends", "delayed", "delayed_any",
    # delay policy (delay_amplitude is τ for a constant delay) and history ring size
    "delay_kind", "delay_amplitude", "delay_omega", "history_size",
    # backlash (5)-(6)
    "hysteresis", "alpha", "c", "b1", "w0",
    # d(t) tabulated at the stage times (rows 3k, 3k + 1, 3k + 2) and the held noise, (·, N, m)
    "disturbed", "disturbance", "noisy", "noise",
    # [x_d, y_m^(r)] at the stage times (rows 3k, 3k + 1, 3k + 2), (3 n_steps + 1, n + m)
    "reference",
    # controller
    "A_T", "B_T", "C", "K_C", "K_O_T", "P1_K_O", "R_inv_T", "gamma0", "gain1", "gain2",
    "D1", "D2", "threshold1", "threshold2", "compensators", "regularised", "epsilon",
    "nominal", "nominal_kind", "nominal_parameters",
    # approximator
    "approximator", "weight", "centres", "delta", "sigma",
    # numpy's float64 inner loops of exp, expm1, power: (3, 2) addresses (function, data)
    "loops"))
Outputs = namedtuple("Outputs", (
    "y", "u", "u_applied", "x", "x_hat", "theta0_hat", "theta1_norm", "theta2_norm", "diverged",
    "diverged_time", "Theta_final"))
FuzzyWorkspace = namedtuple("FuzzyWorkspace", (
    "lower", "upper", "width", "xi_left", "xi_right", "y", "orders", "terms_lower", "terms_upper", "loop_scratch"))
Workspace = namedtuple("Workspace", (
    "fuzzy", "values", "regressor", "y", "y_measured", "output_error", "tracking_error", "x_d", "y_m_r",
    "F_hat", "G_hat", "robust", "theta0_term", "v", "u", "u_hold", "applied", "matrix", "rhs", "pivots",
    "F_plant", "G_plant", "F_delayed", "G_delayed", "x_delayed", "w", "v_last", "w_last", "terms",
    "history_x", "history_x_dot", "history_count", "grow", "loop_scratch", "loop_values"))

NO_DELAY, CONSTANT_DELAY, SINUSOIDAL_ABS, SINUSOIDAL_CLIP = 0, 1, 2, 3


@allocating
def _fuzzy_workspace(n, M, K):
    """Scratch of `evaluate` for n inputs, M rules and K outputs; the sort orders start as the identity."""
    orders = np.empty((K, 2, M), dtype=np.int64)  # sort permutations per output and side
    for i in range(K):
        for side in range(2):
            for r in range(M):
                orders[i, side, r] = r
    return FuzzyWorkspace(np.empty(M), np.empty(M), np.empty(M), np.empty(M), np.empty(M),  # lower … xi_right
                          np.empty(M), orders, np.empty(n), np.empty(n),  # y, orders, terms
                          np.empty(8, dtype=np.int64))  # loop_scratch


@allocating
def evaluate_batch(kind, weight, x, theta, centres, delta, sigma, loops, values, regressor):
    """`evaluate` at every state of a batch: x (N, n), theta (N, K, p) C-contiguous, into
    values (N, K) and regressor (N, K, p) (IT2Approximator/Type1Approximator.evaluate)."""
    N, n = x.shape
    K, p = theta.shape[1], theta.shape[2]
    ws = _fuzzy_workspace(n, centres.shape[0], K)
    x_flat, theta_flat = x.reshape(N * n), theta.reshape(N * K * p)
    for i in range(N):
        evaluate(kind, weight, x_flat, i * n, theta_flat, i * K * p, centres, delta, sigma, values[i], regressor[i],
                 ws, loops)


@allocating
def _workspace(md):
    """Scratch arrays of one run (allocated once per run, never in the step loop)."""
    n, m, K, p = md.n, md.m, md.K, md.p
    fuzzy = _fuzzy_workspace(n, md.centres.shape[0], K)
    return Workspace(
        fuzzy, np.empty(K), np.empty((K, p)),  # values, regressor
        np.empty(m), np.empty(m), np.empty(m), np.empty(n), np.empty(n), np.empty(m),  # y … y_m_r
        np.empty(m), np.empty((m, m)), np.empty(m), np.empty(m), np.empty(m),  # F_hat … v
        np.empty(m), np.empty(m), np.empty(m), np.empty((m, m)), np.empty(m),  # u … rhs
        np.empty(m, dtype=np.int64),  # pivots
        np.empty(m), np.empty((m, m)), np.empty(m), np.empty((m, m)), np.empty(n),  # F_plant … x_delayed
        np.empty(m), np.empty(m), np.empty(m),  # w, v_last, w_last
        np.empty(max(K * p, n, m)),  # terms of a sum
        np.empty((md.history_size, n)), np.empty((md.history_size, n)), np.zeros(1, dtype=np.int64),  # history
        np.empty(m), np.empty(8, dtype=np.int64), np.empty(3))  # grow (backlash), loop_scratch, loop_values


@inlined
def _copy(source, source_start, target, target_start, count):
    for j in range(count):
        target[target_start + j] = source[source_start + j]


# ----------------------------------------------------------------------------- linear algebra
@inlined
def _vecmat(v, v_start, M, out, out_start, accumulate):
    """batched.vecmat for one row: v[v_start:] @ M, summed in order, into out[out_start:]
    (accumulate: added to what is there, the next term of a sum of vecmat's)."""
    for j in range(M.shape[1]):
        total = 0.0
        for a in range(M.shape[0]):
            total += v[v_start + a] * M[a, j]
        out[out_start + j] = out[out_start + j] + total if accumulate else total


@inlined
def _fill(a, value):
    for j in range(a.size):
        a[j] = value


@inlined
def _solve_gain(md, G, v, matrix, rhs, pivots, u):
    """Controller.solve_gain: u = [Ĝ + G₀]⁻¹ v, Tikhonov-regularised when ε is set (Remark 3);
    NaN when the matrix is non-finite or singular."""
    m = md.m
    for a in range(m):
        if md.regularised:  # (GᵀG + εI)⁻¹ Gᵀ v
            for c in range(m):
                total = 0.0
                for b in range(m):
                    total += G[b, a] * G[b, c]
                matrix[a, c] = total + md.epsilon * (1.0 if a == c else 0.0)
            total = 0.0
            for b in range(m):
                total += G[b, a] * v[b]
            rhs[a] = total
        else:
            for c in range(m):
                matrix[a, c] = G[a, c]
            rhs[a] = v[a]
    if not (all_finite(matrix) and all_finite(rhs)):
        _fill(u, math.nan)
        return
    regular = lu_factor(matrix, pivots)
    if not gain_is_invertible(matrix, regular):
        _fill(u, math.nan)
        return
    _copy(rhs, 0, u, 0, m)
    lu_solve(matrix, pivots, u)


# ----------------------------------------------------------------------------- projection
@inlined
def _sum_of_products(a, a_start, b, b_start, count, terms):
    """np.sum(a * b) over count contiguous entries."""
    for j in range(count):
        terms[j] = a[a_start + j] * b[b_start + j]
    return np_sum(terms, count)


@inlined
def _project(X, start, dX, count, threshold, terms):
    """project, (46)-(47), on the block X[start:start + count] and its update dX[start:…]:
    on the sphere ‖Θ‖² ≥ D²(1 − 1e-9) an outward update loses its radial part."""
    norm_sq = _sum_of_products(X, start, X, start, count, terms)
    outward = _sum_of_products(X, start, dX, start, count, terms)
    if norm_sq >= threshold and outward > 0:
        scale = outward / norm_sq
        for j in range(start, start + count):
            dX[j] = dX[j] - scale * X[j]


@inlined
def _clip_to_ball(X, start, count, radius, terms):
    """clip_to_ball on the block X[start:start + count]: ‖Θ‖ > D is rescaled onto the sphere."""
    norm = math.sqrt(_sum_of_products(X, start, X, start, count, terms))
    if norm > radius:
        factor = radius / norm
        for j in range(start, start + count):
            X[j] = X[j] * factor


# ----------------------------------------------------------------------------- control laws
@inlined
def _laws(md, ws, run, X, use_hold, dX):
    """Controller.laws, (29)-(31), (40)-(47), into ws.u and dX[n:] (x̂̇, θ̂₀̇, Θ̇).

    ws.y_measured, ws.x_d, ws.y_m_r hold the stage's measured output and reference.
    use_hold: u = ws.u_hold (zero-order hold) instead of (40).
    """
    n, m, p = md.n, md.m, md.p
    theta0, Theta = X[2 * n], 2 * n + 1  # θ̂₀ and the offset of Θ in X
    oe, te = ws.output_error, ws.tracking_error
    _vecmat(X, n, md.C, oe, 0, False)
    for j in range(m):
        oe[j] = ws.y_measured[j] - oe[j]  # y − Cᵀx̂ = Cᵀe
    for a in range(n):
        te[a] = ws.x_d[a] - X[n + a]  # ê = x_d − x̂
    evaluate(md.approximator, md.weight, X, n, X, Theta, md.centres, md.delta, md.sigma, ws.values, ws.regressor,
             ws.fuzzy, md.loops)
    F_hat, G_hat = ws.F_hat, ws.G_hat
    for i in range(m):  # (27)-(28), plus F₀₁, G₀ for a nominal model
        F_hat[i] = ws.values[i]
        for j in range(m):
            G_hat[i, j] = ws.values[m + i * m + j]
    if md.nominal:
        drift_and_gain(md.nominal_kind, md.nominal_parameters, run, X, n, ws.F_plant, ws.G_plant, md.loops,
                       ws.loop_scratch, ws.loop_values)
        for i in range(m):
            F_hat[i] = F_hat[i] + ws.F_plant[i]
            for j in range(m):
                G_hat[i, j] = G_hat[i, j] + ws.G_plant[i, j]

    robust, theta0_term, v, u = ws.robust, ws.theta0_term, ws.v, ws.u
    _vecmat(oe, 0, md.R_inv_T, robust, 0, False)
    for j in range(m):
        robust[j] = -robust[j]  # u_inf (41)
    if md.compensators:
        Y_m_norm = math.sqrt(_sum_of_products(ws.x_d, 0, ws.x_d, 0, n, ws.terms))  # ‖Y_m‖ = ‖x_d‖
        for j in range(m):
            robust[j] = robust[j] + -oe[j] * Y_m_norm  # + u_a (42)
            theta0_term[j] = 0.5 * theta0 * oe[j]
        _vecmat(te, 0, md.P1_K_O, robust, 0, True)  # + u_s (43): K_Oᵀ P₁ ê
    else:
        for j in range(m):
            robust[j] = robust[j] + 0.0 + 0.0
            theta0_term[j] = 0.0
    _vecmat(te, 0, md.K_C, v, 0, False)
    for j in range(m):  # (40)
        v[j] = -F_hat[j] + ws.y_m_r[j] + v[j] + robust[j] - theta0_term[j]
    if use_hold:
        _copy(ws.u_hold, 0, u, 0, m)
    else:
        _solve_gain(md, G_hat, v, ws.matrix, ws.rhs, ws.pivots, u)

    applied = ws.applied
    for i in range(m):  # F̂ + Ĝu − robust, plus the θ̂₀ term
        total = 0.0
        for j in range(m):
            total += G_hat[i, j] * u[j]
        applied[i] = F_hat[i] + total - robust[i] + theta0_term[i]
    _vecmat(X, n, md.A_T, dX, n, False)  # (29)
    _vecmat(applied, 0, md.B_T, dX, n, True)
    _vecmat(oe, 0, md.K_O_T, dX, n, True)

    if md.compensators:
        dX[2 * n] = md.gamma0 * _sum_of_products(oe, 0, oe, 0, m, ws.terms)  # (31)
    else:
        dX[2 * n] = 0.0
    regressor = ws.regressor
    for i in range(m):
        for q in range(p):
            dX[Theta + i * p + q] = md.gain1 * regressor[i, q] * oe[i]  # (44)
            for j in range(m):
                r = m + i * m + j
                dX[Theta + r * p + q] = md.gain2 * regressor[r, q] * (oe[i] * u[j])  # (45)
    _project(X, Theta, dX, m * p, md.threshold1, ws.terms)  # (46)
    _project(X, Theta + m * p, dX, m * m * p, md.threshold2, ws.terms)  # (47)


# ----------------------------------------------------------------------------- scenario
@kernel
def _reference_value(scale, shift, omega, phase, offset, i, k, t):
    """Reference.derivative: the k-th derivative of y_i,m at t (scale[i, k] = a_i ω_i^k, shift[k] = k π/2)."""
    value = scale[i, k] * math.sin(omega[i] * t + phase[i] + shift[k])
    return value + (offset[i] if k == 0 else 0.0)


@allocating
def reference_table(scale, shift, omega, phase, offset, relative_degrees, dt, n_steps):
    """Reference.desired at t_k, t_k + dt/2 and t_k + dt (rows 3k, 3k + 1, 3k + 2), as the RK4
    stages of step k ask for it: each row is [x_d (n), y_m^(r) (m)]."""
    m, n = relative_degrees.size, relative_degrees.sum()
    table = np.empty((3 * n_steps + 1, n + m))
    for row in range(table.shape[0]):
        k, stage = row // 3, row % 3
        t = k * dt
        if stage > 0:
            t = t + (0.5 if stage == 1 else 1.0) * dt
        index = 0
        for i in range(m):
            r = relative_degrees[i]
            for order in range(r):
                table[row, index] = _reference_value(scale, shift, omega, phase, offset, i, order, t)
                index += 1
            table[row, n + i] = _reference_value(scale, shift, omega, phase, offset, i, r, t)
    return table


@inlined
def _tau(md, t):
    """τ(t) of the delay policy (delay.py)."""
    if md.delay_kind == CONSTANT_DELAY:
        return md.delay_amplitude
    if md.delay_kind == NO_DELAY:
        return 0.0
    raw = md.delay_amplitude * math.sin(md.delay_omega * t)
    if md.delay_kind == SINUSOIDAL_ABS:
        return abs(raw)
    return 0.0 if 0.0 > raw else raw


@inlined
def _history_push(md, ws, X, dX):
    """HistoryBuffer.push of (x, ẋ) at the next grid point."""
    slot = ws.history_count[0] % ws.history_x.shape[0]
    for a in range(md.n):
        ws.history_x[slot, a] = X[a]
        ws.history_x_dot[slot, a] = dX[a]
    ws.history_count[0] += 1


@inlined
def _history_query(md, ws, x0, t, out):
    """HistoryBuffer.query: x0 for t ≤ 0, one-step linear extrapolation past the last point,
    cubic Hermite inside."""
    if t <= 0.0:
        _copy(x0, 0, out, 0, md.n)
        return
    size, dt, hx, hv = ws.history_x.shape[0], md.dt, ws.history_x, ws.history_x_dot
    last = ws.history_count[0] - 1
    ahead = t - last * dt
    if ahead >= 0.0:
        slot = last % size
        for a in range(md.n):
            out[a] = hx[slot, a] + ahead * hv[slot, a]
        return
    k = min(int(t // dt), last - 1)
    s = t / dt - k
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, 3 * s2 - 2 * s3, s3 - s2
    a_slot, b_slot = k % size, (k + 1) % size
    for a in range(md.n):
        out[a] = h00 * hx[a_slot, a] + (h10 * dt) * hv[a_slot, a] + h01 * hx[b_slot, a] + (h11 * dt) * hv[b_slot, a]


@inlined
def _backlash(md, ws, v0, w0, v1, out):
    """hysteresis.step_unchecked, (5)-(6): ω at v1 along the monotone path from the sample (v0, ω0)."""
    alpha, c, b1, grow = md.alpha, md.c, md.b1, ws.grow
    for j in range(v1.size):
        grow[j] = -alpha * abs(v1[j] - v0[j])
    numpy_unary(md.loops, EXPM1, grow, 0, v1.size, ws.loop_scratch)
    for j in range(v1.size):
        delta = v1[j] - v0[j]
        out[j] = w0[j] + c * delta + -grow[j] * ((b1 - c) * sign(delta) / alpha - (w0[j] - c * v0[j]))  # (6)


@inlined
def _actuator(md, ws, k, accept):
    """ω = P[u] into ws.w; at stage 1 (accept) the sample u(t_k) is accepted, ω(0) = w0 (errata 7)."""
    m, u, w = md.m, ws.u, ws.w
    if not md.hysteresis:
        _copy(u, 0, w, 0, m)
        return
    if accept and k == 0:
        _fill(w, md.w0)
    else:
        _backlash(md, ws, ws.v_last, ws.w_last, u, w)
    if accept:
        _copy(u, 0, ws.v_last, 0, m)
        _copy(w, 0, ws.w_last, 0, m)


# ----------------------------------------------------------------------------- one stage
@inlined
def _derivative(md, ws, run, x0, t, k, X, d_index, use_hold, accept, dX):
    """dX/dt at (t, X) of the stage: the laws, the actuator, then the plant (10).

    k: the step (its noise sample is held); d_index: the row of the tabulated d(t) and reference;
    accept: stage 1, where the backlash accepts the sample."""
    n, m = md.n, md.m
    _vecmat(X, 0, md.C, ws.y, 0, False)  # y = Cᵀx
    for j in range(m):
        ws.y_measured[j] = ws.y[j] + md.noise[k, run, j] if md.noisy else ws.y[j]
    for a in range(n):
        ws.x_d[a] = md.reference[d_index, a]
    for i in range(m):
        ws.y_m_r[i] = md.reference[d_index, n + i]
    _laws(md, ws, run, X, use_hold, dX)
    _actuator(md, ws, k, accept)

    F, G, w = ws.F_plant, ws.G_plant, ws.w
    drift_and_gain(md.plant_kind, md.plant_parameters, run, X, 0, F, G, md.loops, ws.loop_scratch, ws.loop_values)
    if md.delayed_any:
        _history_query(md, ws, x0, t - _tau(md, t), ws.x_delayed)
        drift_and_gain(md.plant_kind, md.plant_parameters, run, ws.x_delayed, 0, ws.F_delayed, ws.G_delayed, md.loops,
                       ws.loop_scratch, ws.loop_values)
        for i in range(m):
            if md.delayed[i]:
                F[i] = ws.F_delayed[i]  # (67): f_i(x(t − τ))
    for a in range(n - 1):
        dX[a] = X[a + 1]  # chains of integrators; each block's last state is set below
    for i in range(m):
        total = 0.0
        for j in range(m):
            total += G[i, j] * w[j]
        accel = F[i] + total  # (10): f_i + Σ_j g_ij ω_j
        if md.disturbed:
            accel = accel - md.disturbance[d_index, run, i]  # (1): − d_i
        dX[md.block_ends[i]] = accel


# ----------------------------------------------------------------------------- one run
@inlined
def _record(md, ws, run, j, X, out):
    n, m, p, Theta = md.n, md.m, md.p, 2 * md.n + 1
    for i in range(m):
        out.y[run, j, i] = ws.y[i]
        out.u[run, j, i] = ws.u[i]
        out.u_applied[run, j, i] = ws.w[i]
    for a in range(n):
        out.x[run, j, a] = X[a]
        out.x_hat[run, j, a] = X[n + a]
    out.theta0_hat[run, j] = X[2 * n]
    out.theta1_norm[run, j] = math.sqrt(_sum_of_products(X, Theta, X, Theta, m * p, ws.terms))
    out.theta2_norm[run, j] = math.sqrt(_sum_of_products(X, Theta + m * p, X, Theta + m * p, m * m * p, ws.terms))


@inlined
def _diverged(md, X):
    for value in X:
        if not (math.isfinite(value) and abs(value) <= md.divergence_bound):
            return True
    return False


@allocating
def run(md, run_index, X0, out):
    """Simulate run `run_index` from the packed initial state X0 (size,), into out[run_index]."""
    size = X0.size
    _integrate(md, _workspace(md), run_index, X0.copy(), np.empty(size), np.empty(size), np.empty((4, size)),
               X0[:md.n].copy(), out)


@kernel
def _integrate(md, ws, run_index, X, X_new, X_stage, F, x0, out):
    """The step loop of `run` from X (the initial state; updated in place); x0: x(0) for the
    history's initial function; X_new, X_stage, F: scratch."""
    m, p, dt, Theta = md.m, md.p, md.dt, 2 * md.n + 1
    size = X.size
    for k in range(md.n_steps + 1):
        t = k * dt
        last = k == md.n_steps
        # classical RK4 stages at t, t + dt/2, t + dt/2, t + dt; one call site of the
        # inlined _derivative (stage 0 evaluates at X itself, copied into X_stage)
        for stage in range(4):
            h = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0) * dt
            if stage == 0:
                _copy(X, 0, X_stage, 0, size)
            else:
                for a in range(size):
                    X_stage[a] = X[a] + h * F[stage - 1, a]
            d_index = 3 * k + (0 if stage == 0 else (1 if stage < 3 else 2))
            _derivative(md, ws, run_index, x0, t + h, k, X_stage, d_index, md.zoh and stage > 0, stage == 0,
                        F[stage])
            if stage == 0:
                if md.delayed_any:
                    _history_push(md, ws, X, F[0])
                if k % md.record_every == 0:
                    _record(md, ws, run_index, k // md.record_every, X, out)
                if last:
                    break
                _copy(ws.u, 0, ws.u_hold, 0, m)
        if last:
            break
        for a in range(size):
            X_new[a] = X[a] + dt / 6.0 * (F[0, a] + 2 * F[1, a] + 2 * F[2, a] + F[3, a])
        _clip_to_ball(X_new, Theta, m * p, md.D1, ws.terms)
        _clip_to_ball(X_new, Theta + m * p, m * m * p, md.D2, ws.terms)
        if _diverged(md, X_new):  # frozen at the last finite state, marked at t + dt
            out.diverged[run_index] = True
            out.diverged_time[run_index] = t + dt
            break
        _copy(X_new, 0, X, 0, size)
    for i in range(md.K):
        for q in range(p):
            out.Theta_final[run_index, i, q] = X[Theta + i * p + q]


@allocating
def run_all(md, X0, out):
    """Every run of the batch in turn (X0: (N, size) packed initial states)."""
    for i in range(X0.shape[0]):
        run(md, i, X0[i], out)

