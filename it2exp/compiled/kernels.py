"""Numba kernels of the compiled engine: it2exp.sim.simulate for a block of runs in lanes.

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
   Their lane forms (`lane_total`, `lane_dot`, `lane_sum_of_products`) do the same in every lane.
2. The fuzzy approximators of it2exp.fuzzy, (17)-(28), at the states of a block of lanes
   (`evaluate`), or at each state of a batch (`evaluate_batch`, behind
   engine.evaluate_compiled); and EIASC for a batch of interval weighted averages
   (`eiasc_batch`, behind engine.eiasc_compiled).
3. F(x), G(x) of every plant of it2exp.plants, from packed parameters (plants.py).
4. The closed loop. `run_block` integrates a block of runs, one per lane, exactly as
   `simulate` integrates each row of its batch: RK4 with the control law at every stage
   (or held over the step, zoh), the backlash accepted at each grid sample, the history
   buffer pushed at stage 1, the projection clipping after each step, divergence freezing
   and recording. Lanes do not interact, so a run gets the bits it gets alone, in any lane
   of a block of any width. Everything runs in loops over the lanes, in vector
   instructions, except the C library calls (sin, cos, log, exp) and the plants other than
   the arms, which go lane by lane, and gain solves above 2×2 (pivoting branches on the
   data; at 2×2 a select picks the pivot row). No numba threads: parallelism over
   runs comes from the runner, which calls run_block (it releases the GIL) from its own
   threads, one block each, so NUMBA_NUM_THREADS needs no setting.

Lanes. Every per-run array has a trailing lane axis; `lanes` is a tuple whose length is the
block's width (numba folds len() of a tuple to a constant, so each width is compiled
once): width 1 compiles to straight scalar code, width LANES to loops over the runs in
vector instructions (engine.py picks the width per block).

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
# per-block set-up, and sums of more than 128 terms) switch it back on; those that Python
# calls (run_block, evaluate_batch, eiasc_batch, …) release the GIL, so the runner can run
# blocks in threads.
kernel = njit(cache=True, error_model="numpy", _nrt=False)
allocating = njit(cache=True, error_model="numpy", _nrt=True, nogil=True)
# The kernels that take the Model or a Workspace, and the small helpers of the step, are
# inlined into their callers (numba's IR inlining; the arithmetic is unchanged): numba
# passes a tuple argument member by member, and those hundreds of scalars per call cost
# more than the work in them (a case-3 run: ~40 ms called, ~18 ms inlined). Each is
# inlined at one call site where it can (one loop over the RK4 stages, one over the two
# sides of the type reduction), and `evaluate` (once a stage) stays a kernel of its own,
# which keeps the cold compile to minutes.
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


# ----------------------------------------------------------------------------- lanes
# A block of runs has every per-run array with a trailing lane axis, and the innermost
# loops run over it, so that the compiler turns them into vector instructions across runs.
# Each lane's operations are the scalar ones, in the same order (vector lanes round as
# scalars do, and nothing is contracted or reassociated), so a run gets the same bits
# whichever lane and block it is in.
# The wide width. At 8, 16 or 32 the compiler unrolls each lane loop into scalar code
# instead of vectorising it (measured on a loop of this shape; the whole engine at width 8
# took 26 ms a run, slower than width 1); at 64 it vectorises, with one overlap test per loop.
LANES = 64


@inlined
def lane_total(lanes, a, start, n, out, row, acc):
    """einsum_total in every lane: out[row, l] = Σ_i a[start + i, l] in numpy's order (acc: (≥2, L) scratch; L = len(lanes))."""
    _lane_einsum(lanes, a, start, a, start, n, out, row, acc, False)


@inlined
def lane_dot(lanes, a, a_start, b, b_start, n, out, row, acc):
    """einsum_dot in every lane: out[row, l] = Σ_i a[a_start + i, l] b[b_start + i, l] in numpy's order."""
    _lane_einsum(lanes, a, a_start, b, b_start, n, out, row, acc, True)


@inlined
def _lane_einsum(lanes, a, a_start, b, b_start, n, out, row, acc, dot):
    """einsum_dot (dot) or einsum_total (b unused) in every lane: even and odd terms in two
    accumulators (acc[0], acc[1] between passes; the first pass starts from a literal 0.0),
    eight terms a pass (a dot nests its products; a total adds pairs), then two a pass
    (one if a single term is left), then their sum."""
    L = len(lanes)  # the lane width, a compile-time constant
    first = True
    i = 0
    while n - i >= 8:
        a0, b0 = a_start + i, b_start + i
        for l in range(L):
            even = 0.0 if first else acc[0, l]
            odd = 0.0 if first else acc[1, l]
            if dot:
                acc[0, l] = a[a0, l] * b[b0, l] + (a[a0 + 2, l] * b[b0 + 2, l] + (
                    a[a0 + 4, l] * b[b0 + 4, l] + (a[a0 + 6, l] * b[b0 + 6, l] + even)))
                acc[1, l] = a[a0 + 1, l] * b[b0 + 1, l] + (a[a0 + 3, l] * b[b0 + 3, l] + (
                    a[a0 + 5, l] * b[b0 + 5, l] + (a[a0 + 7, l] * b[b0 + 7, l] + odd)))
            else:
                acc[0, l] = ((a[a0, l] + a[a0 + 2, l]) + (a[a0 + 4, l] + a[a0 + 6, l])) + even
                acc[1, l] = ((a[a0 + 1, l] + a[a0 + 3, l]) + (a[a0 + 5, l] + a[a0 + 7, l])) + odd
        first = False
        i += 8
    while n - i >= 2:
        j, k = a_start + i, b_start + i
        for l in range(L):
            even = 0.0 if first else acc[0, l]
            odd = 0.0 if first else acc[1, l]
            acc[0, l] = (a[j, l] * b[k, l] if dot else a[j, l]) + even
            acc[1, l] = (a[j + 1, l] * b[k + 1, l] if dot else a[j + 1, l]) + odd
        first = False
        i += 2
    if i < n:
        j, k = a_start + i, b_start + i
        for l in range(L):
            even = 0.0 if first else acc[0, l]
            acc[0, l] = (a[j, l] * b[k, l] if dot else a[j, l]) + even
            acc[1, l] = 0.0 if first else acc[1, l]
        first = False
    for l in range(L):
        out[row, l] = 0.0 + ((0.0 if first else acc[0, l]) + (0.0 if first else acc[1, l]))


@inlined
def lane_sum_of_products(lanes, a, a_start, b, b_start, count, out, row, acc, column):
    """np.sum(a * b) in every lane: out[row, l] = np.sum(a[a_start:a_start + count, l] *
    b[b_start:b_start + count, l]), numpy's pairwise order over the rounded products (each
    product formed where numpy's temporary would hold it; acc: (8, L) scratch). Above 128
    terms (numpy's halving) each lane is summed alone through `column` (count,)."""
    L = len(lanes)  # the lane width, a compile-time constant
    if count > 128:
        for l in range(L):
            for i in range(count):
                column[i] = a[a_start + i, l] * b[b_start + i, l]
            out[row, l] = np_sum(column, count)
        return
    if count < 8:
        for l in range(L):
            acc[0, l] = -0.0
        for i in range(count):
            for l in range(L):
                acc[0, l] = acc[0, l] + a[a_start + i, l] * b[b_start + i, l]
    else:
        for q in range(8):
            for l in range(L):
                acc[q, l] = a[a_start + q, l] * b[b_start + q, l]
        i = 8
        while i < count - count % 8:
            for q in range(8):
                for l in range(L):
                    acc[q, l] = acc[q, l] + a[a_start + i + q, l] * b[b_start + i + q, l]
            i += 8
        for l in range(L):
            acc[0, l] = ((acc[0, l] + acc[1, l]) + (acc[2, l] + acc[3, l])) + ((acc[4, l] + acc[5, l]) + (acc[6, l] + acc[7, l]))
        while i < count:
            for l in range(L):
                acc[0, l] = acc[0, l] + a[a_start + i, l] * b[b_start + i, l]
            i += 1
    for l in range(L):
        out[row, l] = 0.0 + acc[0, l]


# ======================================================================================
# 2. Fuzzy approximators
# ======================================================================================

IT2_EXACT, IT2_NIE_TAN, TYPE1 = 0, 1, 2


@inlined
def reciprocal_if_exact(width):
    """(1/σ, True) when σ is a power of two whose reciprocal is finite (then exact, even if
    subnormal), so that z·(1/σ) is z/σ to the bit: both round the same real number once.
    Else (σ, False): divide."""
    inverse = 1.0 / width
    exact = math.isfinite(inverse) and math.frexp(width)[0] == 0.5 and math.frexp(inverse)[0] == 0.5
    return (inverse, True) if exact else (width, False)


@inlined
def _log_memberships(lanes, x, row, centre, spread, scale, multiply, terms_lower, terms_upper, k):
    """terms_lower[k], terms_upper[k] = the logs of the lower and upper Gaussians of (16) at
    x[row, l]: −½z² with z the distance to the farther (resp. nearer, 0 inside) mean, over σ
    (a product with scale = 1/σ if multiply, else a division by scale = σ)."""
    L = len(lanes)  # the lane width, a compile-time constant
    for l in range(L):
        distance = abs(x[row, l] - centre)
        z_lower = (distance + spread) * scale if multiply else (distance + spread) / scale  # the farther Gaussian (Fig. 2)
        terms_lower[k, l] = -0.5 * (z_lower * z_lower)
        gap = distance - spread
        gap = 0.0 if gap < 0.0 else gap  # np.maximum(gap, 0): 1 inside [c − δ, c + δ]
        z_upper = gap * scale if multiply else gap / scale
        terms_upper[k, l] = -0.5 * (z_upper * z_upper)


@inlined
def firing_interval(lanes, x, x_start, centres, delta, sigma, lower, upper, terms_lower, terms_upper, acc, loops, scratch):
    """RuleBase._firing_interval at the states x[x_start:x_start + n, l] into lower, upper
    (M, L), (17)-(19): product t-norm as exp of a sum of log MFs. The division by σ is a
    product when that gives the same bits (σ = 2 in Section 5.1): lanes share the divider."""
    n_rules, n = centres.shape
    for r in range(n_rules):
        for k in range(n):
            centre, spread = centres[r, k], delta[r, k]
            scale, multiply = reciprocal_if_exact(sigma[r, k])
            if multiply:  # two call sites, each with a constant: no select in the lane loop
                _log_memberships(lanes, x, x_start + k, centre, spread, scale, True, terms_lower, terms_upper, k)
            else:
                _log_memberships(lanes, x, x_start + k, centre, spread, scale, False, terms_lower, terms_upper, k)
        lane_total(lanes, terms_lower, 0, n, lower, r, acc)  # log of (18)
        lane_total(lanes, terms_upper, 0, n, upper, r, acc)  # log of (19)
    numpy_unary(loops, EXP, lower, 0, lower.size, scratch)
    numpy_unary(loops, EXP, upper, 0, upper.size, scratch)


@inlined
def firing_type1(lanes, x, x_start, centres, sigma, firing, terms, acc, loops, scratch):
    """RuleBase._firing_type1 at x[x_start:x_start + n, l]: product of the Gaussians at the centres."""
    L = len(lanes)  # the lane width, a compile-time constant
    n_rules, n = centres.shape
    for r in range(n_rules):
        for k in range(n):
            centre, width = centres[r, k], sigma[r, k]
            for l in range(L):
                z = abs(x[x_start + k, l] - centre) / width
                terms[k, l] = -0.5 * (z * z)
        lane_total(lanes, terms, 0, n, firing, r, acc)
    numpy_unary(loops, EXP, firing, 0, firing.size, scratch)


@inlined
def uniform_if_unfired(lanes, lower, upper, fired):
    """typereduce._uniform_if_unfired per lane: an all-zero firing becomes unit firing (ξ = 1/M)."""
    L = len(lanes)  # the lane width, a compile-time constant
    for l in range(L):
        fired[l] = 0.0
    for r in range(upper.shape[0]):
        for l in range(L):
            fired[l] = fired[l] + (0.0 if upper[r, l] == 0.0 else 1.0)  # NaN counts as fired, as in ndarray.any
    for r in range(upper.shape[0]):
        for l in range(L):
            unfired = fired[l] == 0.0
            lower[r, l] = 1.0 if unfired else lower[r, l]
            upper[r, l] = 1.0 if unfired else upper[r, l]


@allocating
def sorting_network(count):
    """Batcher's odd-even merge sort of `count` items: (C, 2) compare-exchange pairs (i < j),
    in order. Built for the next power of two; a pair reaching past `count` is dropped (it
    would compare with a padding +inf and never swap). 7 rules: 16 pairs (the fewest
    possible), where odd-even transposition takes 21."""
    size = 1
    while size < count:
        size *= 2
    pairs = np.empty((size * size, 2), np.int64)  # more than the (log²s − log s + 4)s/4 pairs
    found = 0
    span = 1
    while span < size:
        gap = span
        while gap >= 1:
            for j in range(gap % span, size - gap, 2 * gap):
                for i in range(min(gap, size - j - gap)):
                    a, b = i + j, i + j + gap
                    if a // (2 * span) == b // (2 * span) and b < count:
                        pairs[found, 0], pairs[found, 1] = a, b
                        found += 1
            gap //= 2
        span *= 2
    return pairs[:found].copy()


@inlined
def sort_pairs(lanes, network, ys, widths):
    """Sort every lane's rules by (y, width), numpy's complex order, in place: the
    compare-exchanges of `network` (sorting_network), the same steps in every lane; ys,
    widths flat (M L,), rule r at r L. Rules with equal (y, width) are interchangeable, so
    any correct sort gives the reference's sorted values. (Non-finite values, which numpy
    orders last, occur only in a stage whose step is then discarded as diverged.)"""
    L = len(lanes)  # the lane width, a compile-time constant
    for c in range(network.shape[0]):
        j, k = network[c, 0] * L, network[c, 1] * L
        for l in range(L):
            y0, w0, y1, w1 = ys[j + l], widths[j + l], ys[k + l], widths[k + l]
            swap = (y1 < y0) | ((y1 == y0) & (w1 < w0))
            ys[j + l] = y1 if swap else y0
            ys[k + l] = y0 if swap else y1
            widths[j + l] = w1 if swap else w0
            widths[k + l] = w0 if swap else w1


@inlined
def _exchange(y0, w0, y1, w1):
    """One compare-exchange of sort_pairs on values: the pair in (y, width) order."""
    swap = (y1 < y0) | ((y1 == y0) & (w1 < w0))
    return (y1 if swap else y0), (w1 if swap else w0), (y0 if swap else y1), (w0 if swap else w1)


@inlined
def _scan_step(numerator, denominator, best, threshold, total, y, w, y_next, real, last):
    """One rule of exact_side's scan: the running sums past the rule (y, w), and the best
    switch point so far (a candidate only at a real rule ending a group of tied y)."""
    numerator = numerator + y * w
    denominator = denominator + w
    candidate = numerator / denominator
    better = real & (last | (y < y_next)) & (candidate < best)
    return (numerator, denominator, (candidate if better else best), (y if better else threshold),
            (denominator if better else total))


REGISTER_RULES = 8  # up to this many rules, exact_side sorts and scans each lane in registers


@inlined
def _sorted_scan_in_registers(lanes, n_rules, ys, widths, side):
    """sort_pairs and the scan of exact_side at once, for n_rules ≤ REGISTER_RULES: each lane's
    rules are loaded once, sorted by Batcher's network for 8 (19 compare-exchanges; rows
    n_rules … 7 of ys are +inf, set by _fuzzy_workspace, so they sort last and never count),
    and scanned, with no sorted copy stored. The same sums in the same order as the scan over
    the sorted arrays, so the same bits."""
    L = len(lanes)  # the lane width, a compile-time constant
    for l in range(L):
        y0, y1, y2, y3 = ys[l], ys[L + l], ys[2 * L + l], ys[3 * L + l]
        y4, y5, y6, y7 = ys[4 * L + l], ys[5 * L + l], ys[6 * L + l], ys[7 * L + l]
        w0, w1, w2, w3 = widths[l], widths[L + l], widths[2 * L + l], widths[3 * L + l]
        w4, w5, w6, w7 = widths[4 * L + l], widths[5 * L + l], widths[6 * L + l], widths[7 * L + l]
        y0, w0, y1, w1 = _exchange(y0, w0, y1, w1)  # sorting_network(8), pair by pair
        y2, w2, y3, w3 = _exchange(y2, w2, y3, w3)
        y4, w4, y5, w5 = _exchange(y4, w4, y5, w5)
        y6, w6, y7, w7 = _exchange(y6, w6, y7, w7)
        y0, w0, y2, w2 = _exchange(y0, w0, y2, w2)
        y1, w1, y3, w3 = _exchange(y1, w1, y3, w3)
        y4, w4, y6, w6 = _exchange(y4, w4, y6, w6)
        y5, w5, y7, w7 = _exchange(y5, w5, y7, w7)
        y1, w1, y2, w2 = _exchange(y1, w1, y2, w2)
        y5, w5, y6, w6 = _exchange(y5, w5, y6, w6)
        y0, w0, y4, w4 = _exchange(y0, w0, y4, w4)
        y1, w1, y5, w5 = _exchange(y1, w1, y5, w5)
        y2, w2, y6, w6 = _exchange(y2, w2, y6, w6)
        y3, w3, y7, w7 = _exchange(y3, w3, y7, w7)
        y2, w2, y4, w4 = _exchange(y2, w2, y4, w4)
        y3, w3, y5, w5 = _exchange(y3, w3, y5, w5)
        y1, w1, y2, w2 = _exchange(y1, w1, y2, w2)
        y3, w3, y4, w4 = _exchange(y3, w3, y4, w4)
        y5, w5, y6, w6 = _exchange(y5, w5, y6, w6)
        a, b, best, threshold, total = side[l], side[L + l], math.inf, math.nan, math.nan
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y0, w0, y1, 0 < n_rules, 1 == n_rules)
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y1, w1, y2, 1 < n_rules, 2 == n_rules)
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y2, w2, y3, 2 < n_rules, 3 == n_rules)
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y3, w3, y4, 3 < n_rules, 4 == n_rules)
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y4, w4, y5, 4 < n_rules, 5 == n_rules)
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y5, w5, y6, 5 < n_rules, 6 == n_rules)
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y6, w6, y7, 6 < n_rules, 7 == n_rules)
        a, b, best, threshold, total = _scan_step(a, b, best, threshold, total, y7, w7, y7, 7 < n_rules, 8 == n_rules)
        side[3 * L + l], side[4 * L + l] = threshold, total


@inlined
def exact_side(lanes, theta, start, sign, lower, upper, width, totals, network, y, ys, widths, side, acc, xi):
    """One side of typereduce._basis(exact=True) in every lane, (20)/(22): ξ of the minimising corner.

    The side's consequents are y = sign · theta[start:start + M] (θ_l, or −θ_r for the right
    side: a product with ±1 is exact), copied into y and, with the widths, into the sorting
    scratch ys, widths (flat, rule r at r L) in one pass.

    typereduce._exhaustive_min: running sums over the rules in ascending y from the
    all-lower corner (Σ f_lower: totals[0]); a switch point is a candidate only where a
    group of tied y ends, the first strict minimum wins. Then _corner: f_upper where y ≤ the
    threshold, f_lower elsewhere, divided by that corner's Σf. side (5 L,): numerator,
    denominator, best value, its threshold and its Σf, row q at q L. Flat arrays, so that
    rows lie a compile-time distance apart: as rows of (·, L) arrays (a stride known only
    at run time) the lane loops needed more run-time overlap checks than the vectoriser
    allows and ran in scalar code. Up to REGISTER_RULES rules the sort and the scan run in
    registers (_sorted_scan_in_registers), else over the arrays.
    """
    L = len(lanes)  # the lane width, a compile-time constant
    n_rules = y.shape[0]
    for r in range(n_rules):
        for l in range(L):
            value = sign * theta[start + r, l]
            y[r, l] = value
            ys[r * L + l] = value
            widths[r * L + l] = width[r, l]
    lane_dot(lanes, y, 0, lower, 0, n_rules, totals, 1, acc)  # totals[1] is free until the sides are done
    for l in range(L):
        side[l] = totals[1, l]
        side[L + l] = totals[0, l]
    if n_rules <= REGISTER_RULES:
        _sorted_scan_in_registers(lanes, n_rules, ys, widths, side)
    else:
        for l in range(L):
            side[2 * L + l] = math.inf
            side[3 * L + l] = math.nan
            side[4 * L + l] = math.nan
        sort_pairs(lanes, network, ys, widths)
        for k in range(n_rules):
            last = k + 1 == n_rules
            following = (k if last else k + 1) * L
            for l in range(L):
                numerator = side[l] + ys[k * L + l] * widths[k * L + l]
                denominator = side[L + l] + widths[k * L + l]
                side[l], side[L + l] = numerator, denominator
                candidate = numerator / denominator
                better = (last | (ys[k * L + l] < ys[following + l])) & (candidate < side[2 * L + l])  # a group's end, a new minimum
                side[2 * L + l] = candidate if better else side[2 * L + l]
                side[3 * L + l] = ys[k * L + l] if better else side[3 * L + l]
                side[4 * L + l] = denominator if better else side[4 * L + l]
    for r in range(n_rules):
        for l in range(L):
            xi[r, l] = (upper[r, l] if y[r, l] <= side[3 * L + l] else lower[r, l]) / side[4 * L + l]  # (22)-(23)


@inlined
def normalised(lanes, f, xi, totals, acc):
    """typereduce._normalised in every lane: ξ = f / Σf (Σf into totals[3])."""
    L = len(lanes)  # the lane width, a compile-time constant
    lane_total(lanes, f, 0, f.shape[0], totals, 3, acc)
    for r in range(f.shape[0]):
        for l in range(L):
            xi[r, l] = f[r, l] / totals[3, l]


@kernel
def evaluate(kind, weight, x, x_start, theta, theta_start, centres, delta, sigma, values, regressor, ws, loops):
    """IT2Approximator.evaluate / Type1Approximator.evaluate at L = len(ws.lanes) states, (22)-(28).

    Lane l's state is x[x_start:x_start + n, l], its K parameter rows θ_i = theta[theta_start
    + i p:theta_start + (i + 1) p, l]; fills values (K, L) and regressor (K, p, L).
    ws: a FuzzyWorkspace; loops: Model.loops.
    """
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    n_rules = centres.shape[0]
    K, p = regressor.shape[0], regressor.shape[1]
    totals, acc = ws.totals, ws.acc
    if kind == TYPE1:
        firing_type1(lanes, x, x_start, centres, sigma, ws.upper, ws.terms_upper, acc, loops, ws.loop_scratch)
        uniform_if_unfired(lanes, ws.upper, ws.upper, ws.fired)
        normalised(lanes, ws.upper, ws.xi_left, totals, acc)
        for i in range(K):
            for r in range(n_rules):
                for l in range(L):
                    regressor[i, r, l] = ws.xi_left[r, l]
            lane_dot(lanes, theta, theta_start + i * p, ws.xi_left, 0, n_rules, values, i, acc)
        return
    firing_interval(lanes, x, x_start, centres, delta, sigma, ws.lower, ws.upper, ws.terms_lower, ws.terms_upper, acc, loops,
                    ws.loop_scratch)
    uniform_if_unfired(lanes, ws.lower, ws.upper, ws.fired)
    lane_total(lanes, ws.lower, 0, n_rules, totals, 0, acc)
    for r in range(n_rules):
        for l in range(L):
            if kind == IT2_NIE_TAN:
                ws.width[r, l] = 0.5 * (ws.lower[r, l] + ws.upper[r, l])  # the mid firing
            else:
                ws.width[r, l] = ws.upper[r, l] - ws.lower[r, l]
    if kind == IT2_NIE_TAN:
        normalised(lanes, ws.width, ws.xi_left, totals, acc)
        for r in range(n_rules):
            for l in range(L):
                ws.xi_right[r, l] = ws.xi_left[r, l]
    for i in range(K):
        left, right = theta_start + i * p, theta_start + i * p + n_rules
        if kind == IT2_EXACT:
            for side in range(2):  # one call site: the inlined exact_side is not duplicated
                start, sign = (left, 1.0) if side == 0 else (right, -1.0)  # θ_l, then −θ_r
                # (20), (22) for θ_l; (21), (23) for θ_r
                exact_side(lanes, theta, start, sign, ws.lower, ws.upper, ws.width, totals, ws.network, ws.y, ws.ys,
                           ws.widths, ws.side, acc, ws.xi_left if side == 0 else ws.xi_right)
        # (24): y = w (θ_lᵀ ξ_l + θ_rᵀ ξ_r), regressor w [ξ_l; ξ_r]
        lane_dot(lanes, theta, left, ws.xi_left, 0, n_rules, totals, 1, acc)
        lane_dot(lanes, theta, right, ws.xi_right, 0, n_rules, totals, 2, acc)
        for l in range(L):
            values[i, l] = weight * (totals[1, l] + totals[2, l])
        for r in range(n_rules):
            for l in range(L):
                regressor[i, r, l] = weight * ws.xi_left[r, l]
                regressor[i, n_rules + r, l] = weight * ws.xi_right[r, l]


EIASC_LANES = (False,) * LANES  # eiasc_batch's width: rows advanced together


@allocating
def eiasc_batch(y, lower, upper, out):
    """typereduce._eiasc_min for every row: y (R·M,) the rows of the stacked sides (side-major,
    as typereduce._sides stacks them), lower, upper (N·M,) the firing rows, row i of y using
    firing row i mod N; into out (R,)."""
    M, L = y.size // out.size, len(EIASC_LANES)
    _eiasc_rows(EIASC_LANES, sorting_network(M), y, lower, upper, out, np.empty(M * L), np.empty(M * L), np.empty(L),
                np.empty(L), np.empty(L), np.empty(L))


@kernel
def _eiasc_rows(width_token, network, y, lower, upper, out, ys, width, a, b, value, found):
    """EIASC (Wu & Nie 2011) on blocks of L rows in lockstep, lane index innermost, so that
    no step branches on a row's data (random rows would mispredict every branch).

    Per row, as typereduce._eiasc_min: a = Σ y f_lower and b = Σ f_lower (numpy's einsum
    order), the rules sorted by (y, width) (numpy's complex order: the compare-exchanges of
    `network`; equal pairs are interchangeable), then a += y_k w_k,
    b += w_k in that order, and the result is a/b at the first k where b > 0 and a/b is at
    or below the next rule's y (or k is the last rule). The later k are computed and not
    used. Padding lanes of the last block repeat its first row. ys, width: flat (M L,), rule r at r L."""
    L = len(width_token)
    M = ys.size // L
    R, N = out.size, lower.size // M
    for base in range(0, R, L):
        lanes = min(L, R - base)
        for lane in range(L):
            row = base + lane if lane < lanes else base
            start, firing = row * M, (row % N) * M
            for r in range(M):
                ys[r * L + lane] = y[start + r]
                width[r * L + lane] = upper[firing + r] - lower[firing + r]
            a[lane] = einsum_dot(y, start, lower, firing, M)
            b[lane] = einsum_total(lower, firing, M)
            value[lane] = 0.0
            found[lane] = 0.0
        sort_pairs(width_token, network, ys, width)
        for k in range(M):
            last = k + 1 == M
            row, following = k * L, (k if last else k + 1) * L
            for lane in range(L):
                a_k, b_k = a[lane] + ys[row + lane] * width[row + lane], b[lane] + width[row + lane]
                a[lane], b[lane] = a_k, b_k
                average = a_k / b_k
                stop = (b_k > 0) & ((average <= ys[following + lane]) | last) & (found[lane] == 0.0)
                value[lane] = average if stop else value[lane]
                found[lane] = 1.0 if stop else found[lane]
        for lane in range(lanes):
            out[base + lane] = value[lane]


# ======================================================================================
# 3. Plants
# ======================================================================================

ROBOT2DOF, ROBOT2DOF_VERTICAL, INVERTED_PENDULUM, BELT_MASS = 0, 1, 2, 3


@inlined
def _arm_angles(q1, q2, offset, vertical):
    """The C library calls of _arm: cos q_2, sin q_2 and, with gravity, cos q_1 and
    cos(q_1 + q_2 − offset) (offset = p[7]); zeros for the unused two."""
    if vertical:
        return math.cos(q2), math.sin(q2), math.cos(q1), math.cos(q1 + q2 - offset)
    return math.cos(q2), math.sin(q2), 0.0, 0.0


@inlined
def _arm_values(a1, a2, a3, a4, drift_sign, gravity1, gravity2, dq1, dq2, cos2, sin2, cos1, cos_load, vertical):
    """Robot2Dof (64)-(66) from the angles of _arm_angles (vertical: plus gravity, with
    gravity1 = p[5], gravity2 = p[6]): (F_1, F_2, G_11, G_12, G_21, G_22), G = M⁻¹,
    F = sign · M⁻¹ (C q̇ [+ g(q)])."""
    m11 = a1 + 2.0 * a3 * cos2 + 2.0 * a4 * sin2  # (64): M_11
    m12 = a2 + a3 * cos2 + a4 * sin2  # M_12 = M_21
    det = m11 * a2 - m12 * m12  # plants.base.inverse_2x2
    g11, g12, g21, g22 = a2 / det, -m12 / det, -m12 / det, m11 / det  # (65): G = M⁻¹
    h = a3 * sin2 - a4 * cos2
    force0 = -h * dq2 * dq1 + -h * (dq1 + dq2) * dq2  # C(q, q̇) q̇ of (64)
    force1 = h * dq1 * dq1 + 0.0 * dq2
    if vertical:  # g(q) of Robot2DofVertical._gravity
        load = gravity2 * cos_load
        force0 = force0 + (gravity1 * cos1 + load)
        force1 = force1 + load
    return (drift_sign * (g11 * force0 + g12 * force1), drift_sign * (g21 * force0 + g22 * force1),  # (64): F = −M⁻¹ C q̇
            g11, g12, g21, g22)


@inlined
def _arm(p, x, F, G, vertical):
    """Robot2Dof for one state: p the parameter row, x = (q_1, q̇_1, q_2, q̇_2), into F (2,), G (2, 2)."""
    offset, gravity1, gravity2 = (p[7], p[5], p[6]) if vertical else (0.0, 0.0, 0.0)
    cos2, sin2, cos1, cos_load = _arm_angles(x[0], x[2], offset, vertical)
    F[0], F[1], G[0, 0], G[0, 1], G[1, 0], G[1, 1] = _arm_values(
        p[0], p[1], p[2], p[3], p[4], gravity1, gravity2, x[1], x[3], cos2, sin2, cos1, cos_load, vertical)


@inlined
def _arm_lanes(lanes, P, x, F, G, stage, vertical):
    """_arm in every lane: P the lanes' parameter rows (flat, entry q of lane l at q L),
    x (≥ 4, L) the states, into F (2, L), G (2, 2, L); stage (14 L,) scratch. The C library
    calls go lane by lane; the arithmetic, on flat rows a compile-time distance apart (no
    run-time overlap checks among them), in vector instructions."""
    L = len(lanes)  # the lane width, a compile-time constant
    for l in range(L):
        q1, dq1, q2, dq2 = x[0, l], x[1, l], x[2, l], x[3, l]
        cos2, sin2, cos1, cos_load = _arm_angles(q1, q2, P[7 * L + l] if vertical else 0.0, vertical)
        stage[l], stage[L + l], stage[2 * L + l], stage[3 * L + l] = cos2, sin2, cos1, cos_load
        stage[4 * L + l], stage[5 * L + l] = dq1, dq2
    for l in range(L):
        gravity1, gravity2 = (P[5 * L + l], P[6 * L + l]) if vertical else (0.0, 0.0)
        (stage[8 * L + l], stage[9 * L + l], stage[10 * L + l], stage[11 * L + l], stage[12 * L + l],
         stage[13 * L + l]) = _arm_values(P[l], P[L + l], P[2 * L + l], P[3 * L + l], P[4 * L + l], gravity1, gravity2,
                                          stage[4 * L + l], stage[5 * L + l], stage[l], stage[L + l], stage[2 * L + l],
                                          stage[3 * L + l], vertical)
    for i in range(2):  # a row at a time: one overlap check each
        for l in range(L):
            F[i, l] = stage[(8 + i) * L + l]
        for j in range(2):
            for l in range(L):
                G[i, j, l] = stage[(10 + 2 * i + j) * L + l]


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
    "lower", "upper", "width", "xi_left", "xi_right", "y", "ys", "widths", "terms_lower", "terms_upper", "fired",
    "totals", "side", "acc", "loop_scratch", "network", "lanes"))
# Arrays with a trailing lane axis hold one value per lane; x_d, y_m_r (the reference) are
# shared; the *_one arrays hold one lane's operands for the scalar kernels (plant, solve).
Workspace = namedtuple("Workspace", (
    "fuzzy", "values", "regressor", "y", "y_measured", "output_error", "tracking_error", "x_d", "y_m_r",
    "F_hat", "G_hat", "robust", "theta0_term", "v", "u", "u_hold", "applied",
    "F_plant", "G_plant", "F_delayed", "G_delayed", "x_delayed", "w", "v_last", "w_last", "norms", "acc",
    "history_x", "history_x_dot", "history_count", "grow", "alive", "runs",
    "x_one", "F_one", "G_one", "v_one", "u_one", "matrix", "rhs", "pivots", "terms_one", "loop_scratch",
    "loop_values", "lane_plant", "lane_nominal", "stage", "trace", "lanes"))

TRACE_CHUNK = 32  # records staged in Workspace.trace, lane by lane, before _flush writes them run by run
NO_DELAY, CONSTANT_DELAY, SINUSOIDAL_ABS, SINUSOIDAL_CLIP = 0, 1, 2, 3


@allocating
def _sort_rows(M, L, pad):
    """A flat (max(M, REGISTER_RULES) L,) sorting row set of exact_side: rows M and up hold `pad`."""
    rows = np.empty(max(M, REGISTER_RULES) * L)
    rows[M * L:] = pad
    return rows


@allocating
def _fuzzy_workspace(n, M, lanes):
    """Scratch of `evaluate` for n inputs, M rules and len(lanes) lanes."""
    L = len(lanes)
    return FuzzyWorkspace(np.empty((M, L)), np.empty((M, L)), np.empty((M, L)), np.empty((M, L)),  # lower … xi_left
                          np.empty((M, L)), np.empty((M, L)), _sort_rows(M, L, math.inf), _sort_rows(M, L, 0.0),  # xi_right … widths
                          np.empty((n, L)), np.empty((n, L)), np.empty(L),  # terms, fired
                          np.empty((4, L)), np.empty(5 * L), np.empty((8, L)),  # totals, side, acc
                          np.empty(8, dtype=np.int64), sorting_network(M), lanes)  # loop_scratch, network, width


@allocating
def evaluate_batch(kind, weight, x, theta, centres, delta, sigma, loops, values, regressor, lanes):
    """`evaluate` at every state of a batch, len(lanes) at a time: x (N, n), theta (N, K, p),
    into values (N, K) and regressor (N, K, p) (IT2Approximator/Type1Approximator.evaluate).
    Padding lanes of the last block repeat its first state."""
    N, n = x.shape
    K, p, L = theta.shape[1], theta.shape[2], len(lanes)
    ws = _fuzzy_workspace(n, centres.shape[0], lanes)
    states, parameters = np.empty((n, L)), np.empty((K * p, L))
    values_lanes, regressor_lanes = np.empty((K, L)), np.empty((K, p, L))
    for base in range(0, N, L):
        live = min(L, N - base)
        for l in range(L):
            row = base + l if l < live else base
            for a in range(n):
                states[a, l] = x[row, a]
            for i in range(K):
                for q in range(p):
                    parameters[i * p + q, l] = theta[row, i, q]
        evaluate(kind, weight, states, 0, parameters, 0, centres, delta, sigma, values_lanes, regressor_lanes, ws,
                 loops)
        for l in range(live):
            for i in range(K):
                values[base + l, i] = values_lanes[i, l]
                for q in range(p):
                    regressor[base + l, i, q] = regressor_lanes[i, q, l]


@allocating
def solve_gain_batch(G, v, regularised, epsilon, u, lanes):
    """_solve_gain_2x2_lanes on every column of a batch, len(lanes) at a time: G (2, 2, N),
    v (2, N) into u (2, N) (Controller.solve_gain, transposed). Padding lanes of the last
    block repeat its first column."""
    N, L = v.shape[1], len(lanes)
    matrices, rhs, solution, stage = np.empty((2, 2, L)), np.empty((2, L)), np.empty((2, L)), np.empty(14 * L)
    for base in range(0, N, L):
        live = min(L, N - base)
        for l in range(L):
            column = base + l if l < live else base
            for i in range(2):
                rhs[i, l] = v[i, column]
                for j in range(2):
                    matrices[i, j, l] = G[i, j, column]
        if regularised:
            _solve_gain_2x2_lanes(lanes, True, epsilon, matrices, rhs, solution, stage)
        else:
            _solve_gain_2x2_lanes(lanes, False, epsilon, matrices, rhs, solution, stage)
        for l in range(live):
            for i in range(2):
                u[i, base + l] = solution[i, l]


@allocating
def _workspace(md, lanes):
    """Scratch arrays of a block of len(lanes) runs (allocated once per block, never in the step loop)."""
    n, m, K, p, L = md.n, md.m, md.K, md.p, len(lanes)
    H, terms = md.history_size, max(K * p, n, m)
    return Workspace(
        _fuzzy_workspace(n, md.centres.shape[0], lanes), np.empty((K, L)), np.empty((K, p, L)),  # fuzzy, values, regressor
        np.empty((m, L)), np.empty((m, L)), np.empty((m, L)), np.empty((n, L)), np.empty(n), np.empty(m),  # y … y_m_r
        np.empty((m, L)), np.empty((m, m, L)), np.empty((m, L)), np.empty((m, L)), np.empty((m, L)),  # F_hat … v
        np.empty((m, L)), np.empty((m, L)), np.empty((m, L)),  # u, u_hold, applied
        np.empty((m, L)), np.empty((m, m, L)), np.empty((m, L)), np.empty((m, m, L)), np.empty((n, L)),  # F_plant …
        np.empty((m, L)), np.empty((m, L)), np.empty((m, L)),  # w, v_last, w_last
        np.empty((2, L)), np.empty((8, L)),  # θ norms, sum scratch
        np.empty((H, n, L)), np.empty((H, n, L)), np.zeros(1, dtype=np.int64),  # history
        np.empty((m, L)), np.ones(L), np.zeros(L, dtype=np.int64),  # grow (backlash), alive, runs
        np.empty(n), np.empty(m), np.empty((m, m)), np.empty(m), np.empty(m),  # x_one … u_one
        np.empty((m, m)), np.empty(m), np.empty(m, dtype=np.int64),  # matrix, rhs, pivots
        np.empty(terms), np.empty(8, dtype=np.int64), np.empty(3),  # terms_one … loop_values
        np.empty(md.plant_parameters.shape[1] * L), np.empty(md.nominal_parameters.shape[1] * L),  # lane_plant, lane_nominal
        np.empty(14 * L), np.empty((TRACE_CHUNK, 3 * m + 2 * n + 4, L)), lanes)  # stage (_arm_lanes, _solve_gain_2x2_lanes), trace, the width


@inlined
def _copy(source, source_start, target, target_start, count):
    for j in range(count):
        target[target_start + j] = source[source_start + j]


@inlined
def _copy_lanes(lanes, source, source_start, target, target_start, count):
    L = len(lanes)  # the lane width, a compile-time constant
    for j in range(count):
        for l in range(L):
            target[target_start + j, l] = source[source_start + j, l]


# ----------------------------------------------------------------------------- linear algebra
@inlined
def _vecmat(lanes, v, v_start, M, out, out_start, accumulate, acc):
    """batched.vecmat in every lane: v[v_start:, l] @ M, summed in order, into out[out_start:, l]
    (accumulate: added to what is there, the next term of a sum of vecmat's)."""
    L = len(lanes)  # the lane width, a compile-time constant
    for j in range(M.shape[1]):
        for l in range(L):
            acc[0, l] = 0.0
        for a in range(M.shape[0]):
            weight = M[a, j]
            for l in range(L):
                acc[0, l] = acc[0, l] + v[v_start + a, l] * weight
        for l in range(L):
            out[out_start + j, l] = out[out_start + j, l] + acc[0, l] if accumulate else acc[0, l]


@inlined
def _fill(a, value):
    for j in range(a.size):
        a[j] = value


@inlined
def _solve_gain(md, G, v, matrix, rhs, pivots, u):
    """Controller.solve_gain for one lane: u = [Ĝ + G₀]⁻¹ v, Tikhonov-regularised when ε is
    set (Remark 3); NaN when the matrix is non-finite or singular."""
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


@inlined
def _solve_gain_2x2_lanes(lanes, regularised, epsilon, G, v, u, stage):
    """_solve_gain for m = 2 in every lane: the same operations on values (the pivot row
    picked by a select, as lu_factor picks it), in vector instructions; u (2, L) from G
    (2, 2, L), v (2, L); stage (11 L,) flat scratch (rows a compile-time distance apart).

    The |det| > 1e-300 test calls the C library's log and exp only in lanes where a pivot
    is below 1e-100 in magnitude: elsewhere log|u_11| + log|u_22| ≥ −460.6 and the exp is
    above 1e-200 whatever the rounding, so the test passes."""
    L = len(lanes)  # the lane width, a compile-time constant
    for l in range(L):
        g00, g01, g10, g11, v0, v1 = G[0, 0, l], G[0, 1, l], G[1, 0, l], G[1, 1, l], v[0, l], v[1, l]
        if regularised:  # (GᵀG + εI)⁻¹ Gᵀ v, summed as _solve_gain sums
            a00 = (0.0 + g00 * g00 + g10 * g10) + epsilon * 1.0
            a01 = (0.0 + g00 * g01 + g10 * g11) + epsilon * 0.0
            a10 = (0.0 + g01 * g00 + g11 * g10) + epsilon * 0.0
            a11 = (0.0 + g01 * g01 + g11 * g11) + epsilon * 1.0
            r0, r1 = 0.0 + g00 * v0 + g10 * v1, 0.0 + g01 * v0 + g11 * v1
        else:
            a00, a01, a10, a11, r0, r1 = g00, g01, g10, g11, v0, v1
        stage[l], stage[L + l], stage[2 * L + l], stage[3 * L + l] = a00, a01, a10, a11
        stage[4 * L + l], stage[5 * L + l] = r0, r1
    for l in range(L):  # lu_factor, then lu_solve
        a00, a01, a10, a11 = stage[l], stage[L + l], stage[2 * L + l], stage[3 * L + l]
        r0, r1 = stage[4 * L + l], stage[5 * L + l]
        finite = (math.isfinite(a00) & math.isfinite(a01) & math.isfinite(a10) & math.isfinite(a11)
                  & math.isfinite(r0) & math.isfinite(r1))
        swap = abs(a10) > abs(a00)  # the first largest |a_i1| pivots
        u00, u01 = (a10, a11) if swap else (a00, a01)
        other0, other1 = (a00, a01) if swap else (a10, a11)
        b0, b1 = (r1, r0) if swap else (r0, r1)
        l10 = other0 * (1.0 / u00)  # the multiplier, by the pivot's reciprocal
        dot = 0.0 + l10 * u01
        u11 = other1 - dot
        b1 = fma(-b0, l10, b1)
        b1 = b1 / u11
        b0 = fma(-b1, u01, b0)
        b0 = b0 / u00
        stage[6 * L + l], stage[7 * L + l], stage[8 * L + l], stage[9 * L + l] = u00, u11, b0, b1
        stage[10 * L + l] = 1.0 if finite & (u00 != 0.0) & (u11 != 0.0) else 0.0
    for l in range(L):  # gain_is_invertible, where the pivots alone do not settle it
        u00, u11 = abs(stage[6 * L + l]), abs(stage[7 * L + l])
        if stage[10 * L + l] != 0.0 and not ((u00 >= 1e-100) & (u11 >= 1e-100)):
            stage[10 * L + l] = 1.0 if math.exp(0.0 + math.log(u00) + math.log(u11)) > 1e-300 else 0.0
    for i in range(2):
        for l in range(L):
            u[i, l] = stage[(8 + i) * L + l] if stage[10 * L + l] != 0.0 else math.nan


@inlined
def _solve_gain_lanes(md, ws):
    """ws.u = [Ĝ + G₀]⁻¹ ws.v in every lane: for m = 2 in vector instructions, else lane by
    lane (pivoting branches on the data)."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    m = md.m
    if m == 2:
        if md.regularised:  # two call sites, each with a constant
            _solve_gain_2x2_lanes(lanes, True, md.epsilon, ws.G_hat, ws.v, ws.u, ws.stage)
        else:
            _solve_gain_2x2_lanes(lanes, False, md.epsilon, ws.G_hat, ws.v, ws.u, ws.stage)
        return
    for l in range(L):
        for i in range(m):
            ws.v_one[i] = ws.v[i, l]
            for j in range(m):
                ws.G_one[i, j] = ws.G_hat[i, j, l]
        _solve_gain(md, ws.G_one, ws.v_one, ws.matrix, ws.rhs, ws.pivots, ws.u_one)
        for i in range(m):
            ws.u[i, l] = ws.u_one[i]


@inlined
def _plant_lanes(md, ws, kind, parameters, lane_parameters, x, F, G):
    """drift_and_gain in every lane: F (m, L), G (m, m, L) at the states x[:n, l], with
    each lane's run's parameter row (parameters (N, P); lane_parameters: the same rows
    gathered per lane, flat). The arms in vector instructions (_arm_lanes), the other
    plants lane by lane."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    n, m = md.n, md.m
    if kind == ROBOT2DOF:
        _arm_lanes(lanes, lane_parameters, x, F, G, ws.stage, False)
        return
    if kind == ROBOT2DOF_VERTICAL:
        _arm_lanes(lanes, lane_parameters, x, F, G, ws.stage, True)
        return
    for l in range(L):
        for a in range(n):
            ws.x_one[a] = x[a, l]
        drift_and_gain(kind, parameters, ws.runs[l], ws.x_one, 0, ws.F_one, ws.G_one, md.loops, ws.loop_scratch,
                       ws.loop_values)
        for i in range(m):
            F[i, l] = ws.F_one[i]
            for j in range(m):
                G[i, j, l] = ws.G_one[i, j]


# ----------------------------------------------------------------------------- projection
@inlined
def _sum_of_products(a, a_start, b, b_start, count, ws, row):
    """np.sum(a * b) over count contiguous entries in every lane, into ws.norms[row]."""
    lane_sum_of_products(ws.lanes, a, a_start, b, b_start, count, ws.norms, row, ws.acc, ws.terms_one)


@inlined
def _project(X, start, dX, count, threshold, ws):
    """project, (46)-(47), on the block X[start:start + count] and its update dX[start:…]:
    on the sphere ‖Θ‖² ≥ D²(1 − 1e-9) an outward update loses its radial part."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    _sum_of_products(X, start, X, start, count, ws, 0)
    _sum_of_products(X, start, dX, start, count, ws, 1)
    norms = ws.norms
    for l in range(L):  # once per lane, not per entry: the compiler cannot hoist it (dX may alias norms)
        norm_sq, outward = norms[0, l], norms[1, l]
        norms[0, l] = 1.0 if (norm_sq >= threshold) & (outward > 0) else 0.0  # active
        norms[1, l] = outward / norm_sq  # the radial part's scale
    for j in range(start, start + count):
        for l in range(L):
            dX[j, l] = dX[j, l] - norms[1, l] * X[j, l] if norms[0, l] != 0.0 else dX[j, l]


@inlined
def _clip_to_ball(X, start, count, radius, ws):
    """clip_to_ball on the block X[start:start + count]: ‖Θ‖ > D is rescaled onto the sphere."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    _sum_of_products(X, start, X, start, count, ws, 0)
    norms = ws.norms
    for l in range(L):  # once per lane (see _project)
        norm = math.sqrt(norms[0, l])
        norms[0, l] = 1.0 if norm > radius else 0.0  # outside the ball
        norms[1, l] = radius / norm
    for j in range(start, start + count):
        for l in range(L):
            X[j, l] = X[j, l] * norms[1, l] if norms[0, l] != 0.0 else X[j, l]


# ----------------------------------------------------------------------------- control laws
@inlined
def _laws(md, ws, X, use_hold, dX):
    """Controller.laws, (29)-(31), (40)-(47), into ws.u and dX[n:] (x̂̇, θ̂₀̇, Θ̇), in every lane.

    ws.y_measured, ws.x_d, ws.y_m_r hold the stage's measured output and reference.
    use_hold: u = ws.u_hold (zero-order hold) instead of (40).
    """
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    n, m, p, acc = md.n, md.m, md.p, ws.acc
    theta0, Theta = 2 * n, 2 * n + 1  # the rows of θ̂₀ and of Θ's start in X
    oe, te = ws.output_error, ws.tracking_error
    _vecmat(lanes, X, n, md.C, oe, 0, False, acc)
    for j in range(m):
        for l in range(L):
            oe[j, l] = ws.y_measured[j, l] - oe[j, l]  # y − Cᵀx̂ = Cᵀe
    for a in range(n):
        for l in range(L):
            te[a, l] = ws.x_d[a] - X[n + a, l]  # ê = x_d − x̂
    evaluate(md.approximator, md.weight, X, n, X, Theta, md.centres, md.delta, md.sigma, ws.values, ws.regressor,
             ws.fuzzy, md.loops)
    F_hat, G_hat = ws.F_hat, ws.G_hat
    if md.nominal:
        _plant_lanes(md, ws, md.nominal_kind, md.nominal_parameters, ws.lane_nominal, X[n:], ws.F_plant, ws.G_plant)
    for i in range(m):  # (27)-(28), plus F₀₁, G₀ for a nominal model
        for l in range(L):
            F_hat[i, l] = ws.values[i, l] + ws.F_plant[i, l] if md.nominal else ws.values[i, l]
        for j in range(m):
            for l in range(L):
                value = ws.values[m + i * m + j, l]
                G_hat[i, j, l] = value + ws.G_plant[i, j, l] if md.nominal else value

    robust, theta0_term, v, u = ws.robust, ws.theta0_term, ws.v, ws.u
    _vecmat(lanes, oe, 0, md.R_inv_T, robust, 0, False, acc)
    for j in range(m):
        for l in range(L):
            robust[j, l] = -robust[j, l]  # u_inf (41)
    if md.compensators:
        for a in range(n):
            ws.terms_one[a] = ws.x_d[a] * ws.x_d[a]
        Y_m_norm = math.sqrt(np_sum(ws.terms_one, n))  # ‖Y_m‖ = ‖x_d‖
        for j in range(m):
            for l in range(L):
                robust[j, l] = robust[j, l] + -oe[j, l] * Y_m_norm  # + u_a (42)
                theta0_term[j, l] = 0.5 * X[theta0, l] * oe[j, l]
        _vecmat(lanes, te, 0, md.P1_K_O, robust, 0, True, acc)  # + u_s (43): K_Oᵀ P₁ ê
    else:
        for j in range(m):
            for l in range(L):
                robust[j, l] = robust[j, l] + 0.0 + 0.0
                theta0_term[j, l] = 0.0
    _vecmat(lanes, te, 0, md.K_C, v, 0, False, acc)
    for j in range(m):  # (40)
        for l in range(L):
            v[j, l] = -F_hat[j, l] + ws.y_m_r[j] + v[j, l] + robust[j, l] - theta0_term[j, l]
    if use_hold:
        _copy_lanes(lanes, ws.u_hold, 0, u, 0, m)
    else:
        _solve_gain_lanes(md, ws)

    applied = ws.applied
    for i in range(m):  # F̂ + Ĝu − robust, plus the θ̂₀ term
        for l in range(L):
            acc[0, l] = 0.0
        for j in range(m):
            for l in range(L):
                acc[0, l] = acc[0, l] + G_hat[i, j, l] * u[j, l]
        for l in range(L):
            applied[i, l] = F_hat[i, l] + acc[0, l] - robust[i, l] + theta0_term[i, l]
    _vecmat(lanes, X, n, md.A_T, dX, n, False, acc)  # (29)
    _vecmat(lanes, applied, 0, md.B_T, dX, n, True, acc)
    _vecmat(lanes, oe, 0, md.K_O_T, dX, n, True, acc)

    if md.compensators:
        _sum_of_products(oe, 0, oe, 0, m, ws, 0)
        for l in range(L):
            dX[theta0, l] = md.gamma0 * ws.norms[0, l]  # (31)
    else:
        for l in range(L):
            dX[theta0, l] = 0.0
    regressor = ws.regressor
    for i in range(m):
        for q in range(p):
            for l in range(L):
                dX[Theta + i * p + q, l] = md.gain1 * regressor[i, q, l] * oe[i, l]  # (44)
            for j in range(m):
                r = m + i * m + j
                for l in range(L):
                    dX[Theta + r * p + q, l] = md.gain2 * regressor[r, q, l] * (oe[i, l] * u[j, l])  # (45)
    _project(X, Theta, dX, m * p, md.threshold1, ws)  # (46)
    _project(X, Theta + m * p, dX, m * m * p, md.threshold2, ws)  # (47)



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
    """HistoryBuffer.push of (x, ẋ) at the next grid point, in every lane."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    slot = ws.history_count[0] % ws.history_x.shape[0]
    for a in range(md.n):
        for l in range(L):
            ws.history_x[slot, a, l] = X[a, l]
            ws.history_x_dot[slot, a, l] = dX[a, l]
    ws.history_count[0] += 1


@inlined
def _history_query(md, ws, x0, t, out):
    """HistoryBuffer.query in every lane: x0 for t ≤ 0, one-step linear extrapolation past the
    last point, cubic Hermite inside (t is the same in every lane)."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    if t <= 0.0:
        _copy_lanes(lanes, x0, 0, out, 0, md.n)
        return
    size, dt, hx, hv = ws.history_x.shape[0], md.dt, ws.history_x, ws.history_x_dot
    last = ws.history_count[0] - 1
    ahead = t - last * dt
    if ahead >= 0.0:
        slot = last % size
        for a in range(md.n):
            for l in range(L):
                out[a, l] = hx[slot, a, l] + ahead * hv[slot, a, l]
        return
    k = min(int(t // dt), last - 1)
    s = t / dt - k
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, 3 * s2 - 2 * s3, s3 - s2
    a_slot, b_slot = k % size, (k + 1) % size
    for a in range(md.n):
        for l in range(L):
            out[a, l] = (h00 * hx[a_slot, a, l] + (h10 * dt) * hv[a_slot, a, l] + h01 * hx[b_slot, a, l]
                         + (h11 * dt) * hv[b_slot, a, l])


@inlined
def _backlash(md, ws, v0, w0, v1, out):
    """hysteresis.step_unchecked, (5)-(6), in every lane: ω at v1 along the monotone path from
    the sample (v0, ω0)."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    alpha, c, b1, grow = md.alpha, md.c, md.b1, ws.grow
    for j in range(md.m):
        for l in range(L):
            grow[j, l] = -alpha * abs(v1[j, l] - v0[j, l])
    numpy_unary(md.loops, EXPM1, grow, 0, grow.size, ws.loop_scratch)
    for j in range(md.m):
        for l in range(L):
            delta = v1[j, l] - v0[j, l]
            sign = 1.0 if delta > 0.0 else (-1.0 if delta < 0.0 else (0.0 if delta == 0.0 else math.nan))  # np.sign
            out[j, l] = w0[j, l] + c * delta + -grow[j, l] * ((b1 - c) * sign / alpha - (w0[j, l] - c * v0[j, l]))  # (6)


@inlined
def _actuator(md, ws, k, accept):
    """ω = P[u] into ws.w; at stage 1 (accept) the sample u(t_k) is accepted, ω(0) = w0 (errata 7)."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    m, u, w = md.m, ws.u, ws.w
    if not md.hysteresis:
        _copy_lanes(lanes, u, 0, w, 0, m)
        return
    if accept and k == 0:
        for j in range(m):
            for l in range(L):
                w[j, l] = md.w0
    else:
        _backlash(md, ws, ws.v_last, ws.w_last, u, w)
    if accept:
        _copy_lanes(lanes, u, 0, ws.v_last, 0, m)
        _copy_lanes(lanes, w, 0, ws.w_last, 0, m)


# ----------------------------------------------------------------------------- one stage
@inlined
def _derivative(md, ws, x0, t, k, X, d_index, use_hold, accept, dX):
    """dX/dt at (t, X) of the stage in every lane: the laws, the actuator, then the plant (10).

    k: the step (its noise sample is held); d_index: the row of the tabulated d(t) and reference;
    accept: stage 1, where the backlash accepts the sample."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    n, m, acc, runs = md.n, md.m, ws.acc, ws.runs
    _vecmat(lanes, X, 0, md.C, ws.y, 0, False, acc)  # y = Cᵀx
    for j in range(m):
        for l in range(L):
            ws.y_measured[j, l] = ws.y[j, l] + md.noise[k, runs[l], j] if md.noisy else ws.y[j, l]
    for a in range(n):
        ws.x_d[a] = md.reference[d_index, a]
    for i in range(m):
        ws.y_m_r[i] = md.reference[d_index, n + i]
    _laws(md, ws, X, use_hold, dX)
    _actuator(md, ws, k, accept)

    F, G, w = ws.F_plant, ws.G_plant, ws.w
    _plant_lanes(md, ws, md.plant_kind, md.plant_parameters, ws.lane_plant, X, F, G)
    if md.delayed_any:
        _history_query(md, ws, x0, t - _tau(md, t), ws.x_delayed)
        _plant_lanes(md, ws, md.plant_kind, md.plant_parameters, ws.lane_plant, ws.x_delayed, ws.F_delayed, ws.G_delayed)
        for i in range(m):
            if md.delayed[i]:
                for l in range(L):
                    F[i, l] = ws.F_delayed[i, l]  # (67): f_i(x(t − τ))
    for a in range(n - 1):
        for l in range(L):
            dX[a, l] = X[a + 1, l]  # chains of integrators; each block's last state is set below
    for i in range(m):
        for l in range(L):
            acc[0, l] = 0.0
        for j in range(m):
            for l in range(L):
                acc[0, l] = acc[0, l] + G[i, j, l] * w[j, l]
        end = md.block_ends[i]
        for l in range(L):
            accel = F[i, l] + acc[0, l]  # (10): f_i + Σ_j g_ij ω_j
            dX[end, l] = accel - md.disturbance[d_index, runs[l], i] if md.disturbed else accel  # (1): − d_i


# ----------------------------------------------------------------------------- one block of runs
@inlined
def _record(md, ws, j, X):
    """The traces at record j of every lane, staged in ws.trace[j mod TRACE_CHUNK] (rows: y,
    u, ω, x, x̂, θ̂₀, ‖Θ₁‖, ‖Θ₂‖, then whether the lane's run is alive). Staged because the
    outputs are run-major: written at once, record j of 64 runs touches 64 × 8 pages."""
    L = len(ws.lanes)  # the lane width, a compile-time constant
    n, m, p, Theta = md.n, md.m, md.p, 2 * md.n + 1
    slot, trace = j % TRACE_CHUNK, ws.trace
    _sum_of_products(X, Theta, X, Theta, m * p, ws, 0)
    for l in range(L):
        ws.norms[1, l] = math.sqrt(ws.norms[0, l])
    _sum_of_products(X, Theta + m * p, X, Theta + m * p, m * m * p, ws, 0)
    for i in range(m):
        for l in range(L):
            trace[slot, i, l] = ws.y[i, l]
            trace[slot, m + i, l] = ws.u[i, l]
            trace[slot, 2 * m + i, l] = ws.w[i, l]
    for a in range(n):
        for l in range(L):
            trace[slot, 3 * m + a, l] = X[a, l]
            trace[slot, 3 * m + n + a, l] = X[n + a, l]
    row = 3 * m + 2 * n
    for l in range(L):
        trace[slot, row, l] = X[2 * n, l]
        trace[slot, row + 1, l] = ws.norms[1, l]
        trace[slot, row + 2, l] = math.sqrt(ws.norms[0, l])
        trace[slot, row + 3, l] = ws.alive[l]


@inlined
def _flush(md, ws, base, live, start, count, out):
    """Records start … start + count − 1 (staged in slots 0 … count − 1) of the block's runs
    (lanes 0 … live − 1; the rest pad the block) into the outputs, run by run; a run not
    alive at a record keeps its NaN there."""
    n, m, trace = md.n, md.m, ws.trace
    row = 3 * m + 2 * n
    for l in range(live):
        run = base + l
        for q in range(count):
            if trace[q, row + 3, l] == 0.0:
                continue
            j = start + q
            for i in range(m):
                out.y[run, j, i] = trace[q, i, l]
                out.u[run, j, i] = trace[q, m + i, l]
                out.u_applied[run, j, i] = trace[q, 2 * m + i, l]
            for a in range(n):
                out.x[run, j, a] = trace[q, 3 * m + a, l]
                out.x_hat[run, j, a] = trace[q, 3 * m + n + a, l]
            out.theta0_hat[run, j] = trace[q, row, l]
            out.theta1_norm[run, j] = trace[q, row + 1, l]
            out.theta2_norm[run, j] = trace[q, row + 2, l]


@inlined
def _gather_rows(parameters, runs, rows):
    """rows[q L + l] = parameters[runs[l], q]: each lane's run's parameter row, flat."""
    L = runs.size
    for q in range(parameters.shape[1]):
        for l in range(L):
            rows[q * L + l] = parameters[runs[l], q]


@allocating
def run_block(md, X0, out, base, live, lanes):
    """Runs base … base + live − 1 of the batch (X0: (N, size) packed initial states) in one
    block of len(lanes) lanes; lanes past `live` repeat run `base` and record nothing."""
    size, L = X0.shape[1], len(lanes)
    ws = _workspace(md, lanes)
    X = np.empty((size, L))
    for l in range(L):
        ws.runs[l] = base + l if l < live else base
        for a in range(size):
            X[a, l] = X0[ws.runs[l], a]
    _gather_rows(md.plant_parameters, ws.runs, ws.lane_plant)
    _gather_rows(md.nominal_parameters, ws.runs, ws.lane_nominal)
    x0 = np.empty((md.n, L))
    _copy_lanes(lanes, X, 0, x0, 0, md.n)
    _integrate(md, ws, base, live, X, np.empty((size, L)), np.empty((size, L)), np.empty((4, size, L)), x0, out)


@kernel
def _integrate(md, ws, base, live, X, X_new, X_stage, F, x0, out):
    """The step loop of the runs base … base + live − 1 from X (their initial states, one per
    lane; updated in place); x0: x(0) for the history's initial function; X_new, X_stage, F:
    scratch. A run that leaves the bound is frozen at its last finite state (its lane goes on
    computing, unrecorded); the loop ends when every run has."""
    lanes = ws.lanes
    L = len(lanes)  # the lane width, a compile-time constant
    m, p, dt, Theta = md.m, md.p, md.dt, 2 * md.n + 1
    size = X.shape[0]
    alive = ws.alive
    recorded = flushed = 0  # records staged so far; the first not yet written
    for k in range(md.n_steps + 1):
        t = k * dt
        last = k == md.n_steps
        # classical RK4 stages at t, t + dt/2, t + dt/2, t + dt; one call site of the
        # inlined _derivative (stage 0 evaluates at X itself, copied into X_stage)
        for stage in range(4):
            h = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0) * dt
            if stage == 0:
                _copy_lanes(lanes, X, 0, X_stage, 0, size)
            else:
                for a in range(size):
                    for l in range(L):
                        X_stage[a, l] = X[a, l] + h * F[stage - 1, a, l]
            d_index = 3 * k + (0 if stage == 0 else (1 if stage < 3 else 2))
            _derivative(md, ws, x0, t + h, k, X_stage, d_index, md.zoh and stage > 0, stage == 0, F[stage])
            if stage == 0:
                if md.delayed_any:
                    _history_push(md, ws, X, F[0])
                if k % md.record_every == 0:
                    _record(md, ws, recorded, X)
                    recorded += 1
                    if recorded - flushed == TRACE_CHUNK:
                        _flush(md, ws, base, live, flushed, TRACE_CHUNK, out)
                        flushed = recorded
                if last:
                    break
                _copy_lanes(lanes, ws.u, 0, ws.u_hold, 0, m)
        if last:
            break
        for a in range(size):
            for l in range(L):
                X_new[a, l] = X[a, l] + dt / 6.0 * (F[0, a, l] + 2 * F[1, a, l] + 2 * F[2, a, l] + F[3, a, l])
        _clip_to_ball(X_new, Theta, m * p, md.D1, ws)
        _clip_to_ball(X_new, Theta + m * p, m * m * p, md.D2, ws)
        for l in range(L):  # a run leaving the bound: frozen at its last finite state, marked at t + dt
            ws.norms[0, l] = 0.0
        for a in range(size):
            for l in range(L):
                value = X_new[a, l]
                ws.norms[0, l] = ws.norms[0, l] if (math.isfinite(value) and abs(value) <= md.divergence_bound) else 1.0
        running = dead = 0
        for l in range(L):
            if alive[l] != 0.0 and ws.norms[0, l] != 0.0:
                alive[l] = 0.0
                if l < live:
                    out.diverged[base + l] = True
                    out.diverged_time[base + l] = t + dt
            if l < live and alive[l] != 0.0:
                running += 1
            if alive[l] == 0.0:
                dead += 1
        if dead == 0:  # a copy: choosing X_new or X per entry ran in scalar code (a load from a chosen address)
            _copy_lanes(lanes, X_new, 0, X, 0, size)
        else:
            for l in range(L):
                if alive[l] != 0.0:
                    for a in range(size):
                        X[a, l] = X_new[a, l]
        if running == 0:
            break
    if recorded > flushed:
        _flush(md, ws, base, live, flushed, recorded - flushed, out)
    for l in range(live):
        for i in range(md.K):
            for q in range(p):
                out.Theta_final[base + l, i, q] = X[Theta + i * p + q, l]
