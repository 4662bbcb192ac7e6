"""Type reduction of interval weighted averages, eqs. (20)-(23).

Given the firing interval [f_lower^k, f_upper^k] of M rules and the consequent centroids
y_left^k, y_right^k (theta_l, theta_r in the paper), the reducers return

    yl = min over corners f in {f_lower, f_upper}^M of sum_k y_left^k f^k / sum_k f^k    (20)
    yr = max over corners f in {f_lower, f_upper}^M of sum_k y_right^k f^k / sum_k f^k   (21)

Every function takes arrays of shape (..., M) that broadcast over their leading axes and
returns arrays of shape (...).

Conventions shared by all reducers (and by `basis`):
* Corners whose firing sums to zero are undefined and excluded from (20)-(21).
* If every rule's upper firing is zero, (20)-(21) are undefined: we use uniform weights,
  xi = 1/M, so yl = mean(y_left) and yr = mean(y_right).
* Ties in the consequents are fine: any order of tied rules gives the same optimum.  Where
  several corners attain the optimum, `basis` returns one of them.
* yr is computed as -(the yl problem for -y_right): the max of a weighted average of y is
  minus the min of the weighted average of -y.  Both problems are solved together, stacked
  on a new leading axis of length 2 ("sides"), which halves the number of numpy calls.

The switch point of (20) is a threshold t: the rules with y <= t take f_upper, the others
f_lower ("the first k rules in ascending y" of the KM papers, without materialising the
sort).  In KM and EKM the threshold is never below the smallest y of a rule with positive
upper firing: that rule's y is at or below the optimum, so this excludes no optimum, and it
keeps sum f > 0 when rounding puts a weighted average an ulp below the only fired rule's y.
"""
from __future__ import annotations

import functools

import numpy as np

from ..options import Reducer

# The reducers that compute the exact type-reduced set (Nie-Tan approximates it).
EXACT_METHODS = (Reducer.km, Reducer.ekm, Reducer.eiasc, Reducer.exhaustive)

_ARGUMENT_NAMES = ("f_lower", "f_upper", "y_left", "y_right")


# --------------------------------------------------------------------------- validation


def _as_finite(name, value):
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if array.ndim == 0:
        raise ValueError(f"{name} must have a rule axis, shape (..., M); got a scalar")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    return array


def _checked(f_lower, f_upper, y_left, y_right):
    """Validated float arrays broadcast to one shape (..., M)."""
    arrays = [_as_finite(name, value) for name, value in zip(_ARGUMENT_NAMES, (f_lower, f_upper, y_left, y_right))]
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError:
        shapes = ", ".join(f"{name} {a.shape}" for name, a in zip(_ARGUMENT_NAMES, arrays))
        raise ValueError(f"mismatched shapes, they do not broadcast: {shapes}") from None
    if shape[-1] == 0:
        raise ValueError("f_lower, f_upper, y_left, y_right need at least one rule (M >= 1) on their last axis")
    lower, upper, y_left, y_right = (np.broadcast_to(a, shape) for a in arrays)
    if (lower < 0).any():
        raise ValueError("f_lower must be >= 0 (found f_lower < 0)")
    if (lower > upper).any():
        raise ValueError("f_lower must be <= f_upper (found f_lower > f_upper)")
    return lower, upper, y_left, y_right


def _check_method(method):
    if method not in REDUCERS:
        raise ValueError(f"method must be one of {', '.join(REDUCERS)}, got {method!r}")


# --------------------------------------------------------------------------- helpers


def _uniform_if_unfired(lower, upper):
    """Replace an all-zero firing by unit firing, so that xi = 1/M (documented choice).

    The firing is >= 0 (or NaN, in a diverging run), so a rule set is unfired exactly when
    its sum is 0 (a NaN counts as fired); the sum is quicker than any() over a short axis."""
    unfired = (_total(upper) == 0)[..., None]
    if unfired.any():
        lower = np.where(unfired, 1.0, lower)
        upper = np.where(unfired, 1.0, upper)
    return lower, upper


def _sides(y_left, y_right, firing_shape):
    """(20) and -(21) as one min problem: y = [y_left, -y_right] on a new axis 0, broadcast
    with the firing's shape."""
    shape = np.broadcast_shapes(y_left.shape, y_right.shape, firing_shape)
    y = np.empty((2,) + shape)
    y[0] = y_left
    np.negative(y_right, out=y[1])
    return y


def _prepared(f_lower, f_upper, y_left, y_right):
    """Validated solver arguments (y, f_lower, f_upper), y the stacked sides."""
    lower, upper, y_left, y_right = _checked(f_lower, f_upper, y_left, y_right)
    lower, upper = _uniform_if_unfired(lower, upper)
    return _sides(y_left, y_right, lower.shape), lower, upper


def _ends(minimum):
    """(yl, yr) from the stacked minima."""
    return minimum[0], -minimum[1]


# Reductions over the (short) rule axis: einsum and elementwise minima over the M columns are
# several times faster than .sum(-1) / .min(-1), which pay a per-row overhead.


def rule_dot(a, b):
    """Sum over the rule axis (the last) of a * b, broadcast over the leading axes."""
    return np.einsum("...i,...i->...", a, b)


def _total(a):
    """sum over the rule axis."""
    return np.einsum("...i->...", a)


def _rule_min(a):
    """min over the rule axis."""
    return functools.reduce(np.minimum, np.moveaxis(a, -1, 0))


def _normalised(f):
    return f / _total(f)[..., None]


def _weighted_average(y, f):
    return rule_dot(y, f) / _total(f)


def _smallest_fired(y, upper):
    """Smallest y among the rules with f_upper > 0 (the lowest admissible threshold)."""
    return _rule_min(y + np.where(upper > 0, 0.0, np.inf))


def _corner(y, lower, upper, threshold):
    """Corner firing: f_upper on the rules with y <= threshold, f_lower on the others."""
    return np.where(y <= threshold[..., None], upper, lower)


def _sorted_with(y, width):
    """(y, width) with the rules in ascending order of y.  numpy orders complex numbers by
    real then imaginary part, so one sort of y + i*width carries width along (tied y are
    then ordered by width, which is harmless: any order of tied rules is valid)."""
    packed = np.empty(np.broadcast_shapes(y.shape, width.shape), dtype=complex)
    packed.real, packed.imag = y, width
    packed.sort(axis=-1)
    return packed.real, packed.imag


# --------------------------------------------------------------------------- solvers
# Each solver takes y (..., M) and firing broadcastable to it and returns min_f sum(y f)/sum(f).


def _km_min(y, lower, upper):
    """Karnik-Mendel: y' from the mid firing, then threshold y' -> corner -> y until y stops
    changing (the same threshold gives the same corner, so an unchanged y is the fixed point;
    KM reaches it in at most M iterations)."""
    floor = _smallest_fired(y, upper)
    width = upper - lower
    base_num, base_den, y_width = rule_dot(y, lower), _total(lower), y * width
    threshold = np.maximum(_weighted_average(y, lower + 0.5 * width), floor)
    for _ in range(y.shape[-1] + 1):
        below = y <= threshold[..., None]
        value = (base_num + rule_dot(below, y_width)) / (base_den + rule_dot(below, width))
        if (value == threshold).all():
            break
        threshold = np.maximum(value, floor)
    return value


def _ekm_min(y, lower, upper, k0):
    """Enhanced KM (Wu & Mendel 2009): start with the k0 smallest-y rules at f_upper, then
    update a = sum y f and b = sum f only over the rules whose firing changes.

    k0: initial switch points, broadcastable to y's leading shape (one per side).
    The published algorithm returns a / b; its incremental updates lose digits by
    cancellation when the final sum f is small next to the initial one (e.g. zero lower
    firing and one faintly fired rule: errors ~1e-12 seen), so the value is recomputed once
    at the converged switch point."""
    floor = _smallest_fired(y, upper)
    k_smallest = np.take_along_axis(np.sort(y, axis=-1), np.maximum(k0 - 1, 0)[..., None], axis=-1)[..., 0]
    below = (y <= np.maximum(np.where(k0 > 0, k_smallest, -np.inf), floor)[..., None]).astype(float)
    width = upper - lower
    y_width = y * width
    a, b = rule_dot(y, lower) + rule_dot(below, y_width), _total(lower) + rule_dot(below, width)
    for _ in range(y.shape[-1] + 1):
        new_below = (y <= np.maximum(a / b, floor)[..., None]).astype(float)
        step = new_below - below  # +1: f_lower -> f_upper, -1: back, 0: unchanged
        if not step.any():
            break
        a, b = a + rule_dot(step, y_width), b + rule_dot(step, width)
        below = new_below
    return _weighted_average(y, np.where(below > 0, upper, lower))


def _eiasc_min(y, lower, upper):
    """EIASC (Wu & Nie 2011): start from all-lower firing and switch rules to upper one at a
    time, in ascending y, until the average is at or below the next rule's y."""
    a, b = rule_dot(y, lower), np.broadcast_to(_total(lower), y.shape[:-1])
    y, width = _sorted_with(y, upper - lower)
    m = y.shape[-1]
    value = np.zeros(a.shape)
    done = np.zeros(a.shape, dtype=bool)
    for k in range(m):
        step = np.where(done, 0.0, width[..., k])
        a, b = a + y[..., k] * step, b + step
        average = np.divide(a, b, out=np.zeros_like(a), where=b > 0)
        stop = ~done & (b > 0)
        if k + 1 < m:
            stop &= average <= y[..., k + 1]
        value = np.where(stop, average, value)
        done |= stop
        if done.all():
            break
    return value


def _rules_first(a):
    """Contiguous copy with the rule axis first, so that a[k] is rule k for every case."""
    return np.moveaxis(a, -1, 0).copy()


def _exhaustive_min(y, lower, upper):
    """Every switch point, as running sums over the rules in ascending y: returns (min value,
    threshold t, sum f at t) with the minimising corner = f_upper where y <= t, f_lower elsewhere.

    Candidates are k = 1..M rules at f_upper; k = 0 (all f_lower) is never smaller, since
    moving the lowest-y rules to f_upper adds weight at or below any average.  Only switch
    points that end a group of tied y are candidates, so that "the first k sorted rules" and
    "the rules with y <= t" are the same set; splitting a tie group never gives a smaller
    value (all of its rules move the average the same way).  A candidate with sum f = 0 gives
    NaN, which never compares smaller."""
    numerator, denominator = rule_dot(y, lower), np.broadcast_to(_total(lower), y.shape[:-1])
    y_sorted, width = (_rules_first(a) for a in _sorted_with(y, upper - lower))
    value, threshold, den = np.full(numerator.shape, np.inf), np.empty(numerator.shape), np.empty(numerator.shape)
    m = y_sorted.shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in range(m):
            numerator, denominator = numerator + y_sorted[k] * width[k], denominator + width[k]
            candidate = numerator / denominator
            better = candidate < value
            if k + 1 < m:
                better &= y_sorted[k] < y_sorted[k + 1]
            np.copyto(value, candidate, where=better)
            np.copyto(threshold, y_sorted[k], where=better)
            np.copyto(den, denominator, where=better)
    return value, threshold, den


# --------------------------------------------------------------------------- public reducers


def km(f_lower, f_upper, y_left, y_right):
    """Karnik-Mendel type reduction, (20)-(21): returns (yl, yr), each (...)."""
    return _ends(_km_min(*_prepared(f_lower, f_upper, y_left, y_right)))


def ekm(f_lower, f_upper, y_left, y_right):
    """Enhanced Karnik-Mendel (Wu & Mendel 2009), (20)-(21): returns (yl, yr).

    Initial switch points are the nearest integers to M/2.4 (left) and M/1.7 (right, counted
    in ascending y_right; M minus that in our mirrored form)."""
    y, lower, upper = _prepared(f_lower, f_upper, y_left, y_right)
    m = y.shape[-1]
    k0 = np.array([int(np.floor(m / 2.4 + 0.5)), m - int(np.floor(m / 1.7 + 0.5))]).reshape((2,) + (1,) * (y.ndim - 2))
    return _ends(_ekm_min(y, lower, upper, k0))


def eiasc(f_lower, f_upper, y_left, y_right):
    """Enhanced iterative algorithm with stop condition (Wu & Nie 2011), (20)-(21): (yl, yr)."""
    return _ends(_eiasc_min(*_prepared(f_lower, f_upper, y_left, y_right)))


def exhaustive(f_lower, f_upper, y_left, y_right):
    """Exact (20)-(21) by evaluating every switch point on the sorted consequents: (yl, yr).

    Non-iterative: one sort and running sums over the M rules."""
    return _ends(_exhaustive_min(*_prepared(f_lower, f_upper, y_left, y_right))[0])


def nie_tan(f_lower, f_upper, y_left, y_right):
    """Approximate Nie-Tan reduction: weights f_mid = (f_lower + f_upper)/2 for both ends,
    yl = sum y_left f_mid / sum f_mid, yr = sum y_right f_mid / sum f_mid (not exact)."""
    lower, upper, y_left, y_right = _checked(f_lower, f_upper, y_left, y_right)
    lower, upper = _uniform_if_unfired(lower, upper)
    xi = _normalised(lower + upper)  # f_mid / sum f_mid: the 1/2 cancels (and rounds the least subnormal to 0)
    return rule_dot(xi, y_left), rule_dot(xi, y_right)


# One function per option of it2exp.options.Reducer.
REDUCERS = {Reducer.km: km, Reducer.ekm: ekm, Reducer.eiasc: eiasc, Reducer.exhaustive: exhaustive,
            Reducer.nie_tan: nie_tan}


# --------------------------------------------------------------------------- fuzzy basis (22)-(23)


def basis_unchecked(lower, upper, y_left, y_right, exact):
    """`basis` without input validation, for the approximators' hot path.

    Parameters
    ----------
    lower, upper : ndarray, shape (..., M)
        Float, finite firing with 0 <= lower <= upper; may have fewer leading axes than the
        consequents (it is broadcast).
    y_left, y_right : ndarray, shape (..., M)
        The consequents.
    exact : bool
        An exact reducer's basis (any of EXACT_METHODS: they compute the same one) or
        Nie-Tan's.

    Returns
    -------
    (yl, yr, xi_l, xi_r) as `basis` returns them.
    """
    lower, upper = _uniform_if_unfired(lower, upper)
    if not exact:
        xi = np.broadcast_to(_normalised(lower + upper), np.broadcast_shapes(lower.shape, y_left.shape))  # as nie_tan
        return rule_dot(xi, y_left), rule_dot(xi, y_right), xi, xi
    y = _sides(y_left, y_right, lower.shape)
    value, threshold, den = _exhaustive_min(y, lower, upper)  # (20)-(21)
    xi = _corner(y, lower, upper, threshold) / den[..., None]  # (22)-(23)
    return value[0], -value[1], xi[0], xi[1]


def type1_basis_unchecked(f):
    """The type-1 fuzzy basis f / sum f (..., M) of a float, finite, non-negative firing f
    (..., M), without validation; xi = 1/M where every f is zero."""
    return _normalised(_uniform_if_unfired(f, f)[1])


def basis(f_lower, f_upper, y_left, y_right, method="km"):
    """Type-reduced ends and fuzzy basis vectors, (20)-(23): returns (yl, yr, xi_l, xi_r).

    xi_l = f_l / sum f_l with f_l the corner firing attaining yl (f_upper on the rules whose
    y_left lies at or below the switch point, f_lower above it), in the ORIGINAL rule order,
    so that yl = sum(xi_l * y_left) (22) and yr = sum(xi_r * y_right) (23) to rounding.

    Every exact method ("km", "ekm", "eiasc", "exhaustive") solves the same problem, so they
    all use the exhaustive switch-point evaluation here: it is exact with no convergence
    test, gives the minimising switch point directly (the iterative algorithms would have to
    re-derive it from yl, which is fragile at ties under rounding) and vectorises with no
    data-dependent loop -- one sort and running sums for both ends, O(M log M) per case.
    "nie_tan" gives xi_l = xi_r = f_mid / sum f_mid.  With all firing zero, xi = 1/M.
    """
    _check_method(method)
    lower, upper, y_left, y_right = _checked(f_lower, f_upper, y_left, y_right)
    return basis_unchecked(lower, upper, y_left, y_right, exact=method in EXACT_METHODS)
