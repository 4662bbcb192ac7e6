"""Tests of it2exp.fuzzy.typereduce against oracles independent of the code under test.

Oracle 1: the 2^M enumeration of every corner firing vector f in {f_lower, f_upper}^M,
taking the min (20) / max (21) of the weighted average directly (corners with sum f = 0
are undefined and excluded).
Oracle 2: the continuous centroid of the IT2 uncertain-mean Gaussian sets of Mendel (2001),
Example 9-4 (sigma = 1, m in [5 - d, 5 + d]).  We do not use the book's published
centroid values (we cannot quote them with certainty); instead the oracle is the fixed
point c = int x w_c / int w_c solved with scipy quad + brentq, plus the symmetry
yl + yr = 10 of a set symmetric about 5.
Oracle 3: pyit2fls 0.9.0 (KM, EIASC and Nie-Tan), and a proof that oracle 1 catches a wrong
algorithm (pyit2fls's EKM).
"""
import functools
import itertools
import math

import numpy as np
import pytest

from it2exp.fuzzy.typereduce import EXACT_METHODS, REDUCERS, basis, km, nie_tan

TOL = 1e-12
KINDS = ("generic", "ties", "zero_lower", "type1", "unfired_rules", "wide_range")


# --------------------------------------------------------------------------- oracle 1


@functools.lru_cache(maxsize=None)
def _corners(m):
    """All 2^M corner selectors, row j: bit i of j set = rule i takes f_upper, else f_lower."""
    return ((np.arange(2**m)[:, None] >> np.arange(m)) & 1).astype(float)


def _over_corners(base, increments):
    """s[:, j] = base + sum of increments[:, i] over the rules i selected by corner j
    (doubling: after rule i the second half of the row has rule i at f_upper)."""
    sums = base[:, None]
    for i in range(increments.shape[-1]):
        sums = np.concatenate([sums, sums + increments[:, i : i + 1]], axis=-1)
    return sums


def _enumerate(f_lower, f_upper, y, best):
    """Min (best=np.argmin) or max (np.argmax) over all corners of sum(y f)/sum(f), for (N, M)
    arrays; returns (value, normalised optimal corner)."""
    width = f_upper - f_lower
    numerator = _over_corners((f_lower * y).sum(-1), width * y)
    denominator = _over_corners(f_lower.sum(-1), width)
    excluded = np.inf if best is np.argmin else -np.inf
    values = np.divide(numerator, denominator, out=np.full_like(numerator, excluded), where=denominator > 0)
    index = best(values, axis=-1)
    corner = f_lower + _corners(f_lower.shape[-1])[index] * width
    return values[np.arange(len(index)), index], corner / corner.sum(-1, keepdims=True)


def _oracle(f_lower, f_upper, y_left, y_right):
    yl, xi_l = _enumerate(f_lower, f_upper, y_left, np.argmin)
    yr, xi_r = _enumerate(f_lower, f_upper, y_right, np.argmax)
    return yl, yr, xi_l, xi_r


def _cases(rng, n, m, kind):
    """n random interval weighted averages of M rules, with at least one fired rule each."""
    f_upper = rng.uniform(0.0, 1.0, (n, m))
    f_lower = f_upper * rng.uniform(0.0, 1.0, (n, m))
    y_left = rng.normal(0.0, 2.0, (n, m))
    y_right = rng.normal(0.0, 2.0, (n, m))  # independent: y_right < y_left happens too
    if kind == "ties":
        y_left = rng.integers(-2, 3, (n, m)).astype(float)
        y_right = y_left + rng.integers(0, 2, (n, m))
    elif kind == "zero_lower":
        f_lower[:] = 0.0
    elif kind == "type1":
        f_lower = f_upper.copy()
    elif kind == "unfired_rules":
        off = rng.random((n, m)) < 0.5
        off[np.arange(n), rng.integers(0, m, n)] = False
        f_upper[off] = 0.0
        f_lower = np.where(off | (rng.random((n, 1)) < 0.5), 0.0, f_lower)
    elif kind == "wide_range":
        f_upper = 10.0 ** rng.uniform(-9.0, 0.0, (n, m))
        f_lower = f_upper * rng.choice([0.0, 1e-6, 0.5, 1.0], (n, m))
    return f_lower, f_upper, y_left, y_right


def _all_cases(seed, n_per_kind, ms=range(1, 13)):
    rng = np.random.default_rng(seed)
    for m in ms:
        for kind in KINDS:
            yield m, kind, _cases(rng, n_per_kind, m, kind)


@pytest.fixture(scope="module")
def solved_cases():
    """3,600 cases (M = 1..12, 50 of each kind) with their enumeration optimum, built once."""
    return [(m, kind, case, _oracle(*case)) for m, kind, case in _all_cases(seed=10, n_per_kind=50)]


def test_oracle_is_the_textbook_min_max():
    """The enumeration itself on a case worked by hand: y = [0, 1], f in [0.5, 1] x [0.5, 1]."""
    lower, upper, y = np.array([[0.5, 0.5]]), np.array([[1.0, 1.0]]), np.array([[0.0, 1.0]])
    yl, yr, xi_l, xi_r = _oracle(lower, upper, y, y)
    assert yl[0] == pytest.approx(1 / 3, abs=1e-15) and yr[0] == pytest.approx(2 / 3, abs=1e-15)
    np.testing.assert_allclose(xi_l[0], [2 / 3, 1 / 3], atol=1e-15)
    np.testing.assert_allclose(xi_r[0], [1 / 3, 2 / 3], atol=1e-15)


@pytest.mark.parametrize("method", EXACT_METHODS)
def test_exact_methods_match_enumeration(method, solved_cases):
    reducer = REDUCERS[method]
    for m, kind, case, (want_l, want_r, _, _) in solved_cases:
        yl, yr = reducer(*case)
        assert np.abs(yl - want_l).max() <= TOL, (m, kind)
        assert np.abs(yr - want_r).max() <= TOL, (m, kind)


def test_basis_matches_enumeration(solved_cases):
    for m, kind, case, (want_l, want_r, want_xi_l, want_xi_r) in solved_cases:
        f_lower, f_upper, y_left, y_right = case
        yl, yr, xi_l, xi_r = basis(*case)
        for got, want in ((yl, want_l), (yr, want_r), ((xi_l * y_left).sum(-1), want_l), ((xi_r * y_right).sum(-1), want_r)):
            assert np.abs(got - want).max() <= TOL, (m, kind)
        for xi in (xi_l, xi_r):
            assert (xi >= 0).all() and np.abs(xi.sum(-1) - 1).max() <= TOL
        if kind == "generic":  # the optimal corner is unique: same vector, original rule order
            assert np.abs(xi_l - want_xi_l).max() <= TOL and np.abs(xi_r - want_xi_r).max() <= TOL, m


def test_basis_vectors_are_optimal_corners_under_ties():
    """With ties several corners are optimal; each xi must still be one of the normalised corners."""
    for m, kind, (f_lower, f_upper, y_left, y_right) in _all_cases(seed=12, n_per_kind=40, ms=range(1, 8)):
        _, _, xi_l, xi_r = basis(f_lower, f_upper, y_left, y_right)
        corners = f_lower[:, None, :] + _corners(m) * (f_upper - f_lower)[:, None, :]
        sums = corners.sum(-1, keepdims=True)
        normalised = np.divide(corners, sums, out=np.full_like(corners, np.nan), where=sums > 0)
        for xi in (xi_l, xi_r):
            is_corner = (np.abs(normalised - xi[:, None, :]) <= TOL).all(-1).any(-1)
            assert is_corner.all(), (m, kind)


# --------------------------------------------------------------------------- special cases


@pytest.mark.parametrize("method", tuple(REDUCERS))
def test_all_zero_firing_gives_uniform_weights(method):
    rng = np.random.default_rng(3)
    f_lower, f_upper, y_left, y_right = _cases(rng, 50, 7, "generic")
    dead = np.arange(50) % 3 == 0
    f_lower[dead], f_upper[dead] = 0.0, 0.0
    yl, yr = REDUCERS[method](f_lower, f_upper, y_left, y_right)
    assert np.isfinite(yl).all() and np.isfinite(yr).all()
    np.testing.assert_allclose(yl[dead], y_left[dead].mean(-1), rtol=0, atol=TOL)
    np.testing.assert_allclose(yr[dead], y_right[dead].mean(-1), rtol=0, atol=TOL)
    if method in EXACT_METHODS:  # rows that did fire are unaffected by the dead ones
        want_l, want_r, _, _ = _oracle(f_lower[~dead], f_upper[~dead], y_left[~dead], y_right[~dead])
        assert np.abs(yl[~dead] - want_l).max() <= TOL and np.abs(yr[~dead] - want_r).max() <= TOL
    _, _, xi_l, xi_r = basis(f_lower, f_upper, y_left, y_right, method=method)
    assert (xi_l[dead] == 1 / 7).all() and (xi_r[dead] == 1 / 7).all()


@pytest.mark.parametrize("method", tuple(REDUCERS))
def test_type1_limit_is_the_weighted_average(method):
    rng = np.random.default_rng(4)
    f = rng.uniform(0, 1, (30, 6))
    y_left, y_right = rng.normal(size=(30, 6)), rng.normal(size=(30, 6))
    yl, yr = REDUCERS[method](f, f, y_left, y_right)
    np.testing.assert_allclose(yl, (f * y_left).sum(-1) / f.sum(-1), rtol=0, atol=TOL)
    np.testing.assert_allclose(yr, (f * y_right).sum(-1) / f.sum(-1), rtol=0, atol=TOL)


@pytest.mark.parametrize("method", tuple(REDUCERS))
def test_single_rule_returns_its_consequent(method):
    yl, yr = REDUCERS[method]([[0.2], [0.0]], [[0.9], [0.0]], [[-1.5], [2.0]], [[0.5], [3.0]])
    np.testing.assert_allclose(yl, [-1.5, 2.0], rtol=0, atol=TOL)
    np.testing.assert_allclose(yr, [0.5, 3.0], rtol=0, atol=TOL)


@pytest.mark.parametrize("method", tuple(REDUCERS))
def test_broadcasts_over_leading_axes(method):
    """Firing (N, 1, M) shared by K consequent vectors (K, M): result (N, K), equal to per-case calls."""
    rng = np.random.default_rng(5)
    f_lower, f_upper, _, _ = _cases(rng, 8, 7, "generic")
    y_left, y_right = rng.normal(size=(3, 7)), rng.normal(size=(3, 7))
    yl, yr = REDUCERS[method](f_lower[:, None, :], f_upper[:, None, :], y_left, y_right)
    b = basis(f_lower[:, None, :], f_upper[:, None, :], y_left, y_right, method=method)
    assert yl.shape == yr.shape == b[0].shape == (8, 3) and b[2].shape == b[3].shape == (8, 3, 7)
    for i, k in itertools.product(range(8), range(3)):
        one = REDUCERS[method](f_lower[i], f_upper[i], y_left[k], y_right[k])
        assert (yl[i, k], yr[i, k]) == (one[0], one[1])
        one_basis = basis(f_lower[i], f_upper[i], y_left[k], y_right[k], method=method)
        for got, want in zip(b, one_basis):
            np.testing.assert_array_equal(got[i, k], want)


def test_nie_tan_is_the_mid_firing_average_inside_the_exact_interval():
    rng = np.random.default_rng(6)
    f_lower, f_upper, y_left, y_right = _cases(rng, 500, 7, "generic")
    mid = (f_lower + f_upper) / 2
    yl, yr = nie_tan(f_lower, f_upper, y_left, y_right)
    np.testing.assert_allclose(yl, (mid * y_left).sum(-1) / mid.sum(-1), rtol=0, atol=TOL)
    np.testing.assert_allclose(yr, (mid * y_right).sum(-1) / mid.sum(-1), rtol=0, atol=TOL)
    exact_l, exact_r = km(f_lower, f_upper, y_left, y_right)
    assert (exact_l <= yl + TOL).all() and (yr <= exact_r + TOL).all()
    _, _, xi_l, xi_r = basis(f_lower, f_upper, y_left, y_right, method="nie_tan")
    np.testing.assert_array_equal(xi_l, xi_r)
    np.testing.assert_allclose(xi_l, mid / mid.sum(-1, keepdims=True), rtol=0, atol=TOL)


# --------------------------------------------------------------------------- oracle 2


def _umf(x, m1, m2):
    return math.exp(-0.5 * (x - m1) ** 2) if x < m1 else (math.exp(-0.5 * (x - m2) ** 2) if x > m2 else 1.0)


def _lmf(x, m1, m2):
    return min(math.exp(-0.5 * (x - m1) ** 2), math.exp(-0.5 * (x - m2) ** 2))


@functools.lru_cache(maxsize=None)
def _discretised_set(m1, m2, h):
    """(x, LMF, UMF) on the grid 5 + h k covering [-5, 15] (exactly symmetric about 5)."""
    half = int(round(10.0 / h))
    x = 5.0 + h * np.arange(-half, half + 1)
    return x, np.array([_lmf(v, m1, m2) for v in x]), np.array([_umf(v, m1, m2) for v in x])


@functools.lru_cache(maxsize=None)
def _continuous_left_centroid(m1, m2, a, b):
    """c_l on [a, b]: the root of s - int x w_s / int w_s, w_s = UMF left of s, LMF right of s."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    kinks = (m1, m2, (m1 + m2) / 2)

    def integral(g, lo, hi):
        inner = [p for p in kinks if lo < p < hi] or None
        return quad(g, lo, hi, points=inner, epsabs=1e-14, epsrel=1e-13, limit=200)[0]

    def excess(s):
        numerator = integral(lambda x: x * _umf(x, m1, m2), a, s) + integral(lambda x: x * _lmf(x, m1, m2), s, b)
        denominator = integral(lambda x: _umf(x, m1, m2), a, s) + integral(lambda x: _lmf(x, m1, m2), s, b)
        return s - numerator / denominator

    return brentq(excess, -1.0, 6.0, xtol=1e-14)


@pytest.mark.parametrize("d", [0.0, 0.125, 0.25, 0.375, 0.5, 0.75, 1.0, 1.25, 1.5])
@pytest.mark.parametrize("method", EXACT_METHODS)
def test_centroid_of_example_9_4_sets(method, d):
    """Centroid of the uncertain-mean Gaussian IT2 set (sigma = 1, m in [5-d, 5+d]).

    The nine FOUs are those of Mendel (2001), Example 9-4; we do not compare with the book's
    printed centroids (not quoted here, we cannot recall them with certainty).  Oracles:
    the continuous centroid on [-5, 15] (wide enough that the end weights are < 1e-15) by
    quad + brentq, and symmetry yl + yr = 10.  On a uniform grid of step h the discrete
    centroid is O(h^2) from the continuous one: the first-order term of the switch-point
    jump vanishes because the jump sits at x = c, and the remaining kinks give
    ~ h^2/8 * (derivative jumps of (x - c) w, < 4) / int w (> 1.8) < h^2; we assert <= h^2.
    """
    m1, m2 = 5.0 - d, 5.0 + d
    c_left = _continuous_left_centroid(m1, m2, -5.0, 15.0)
    for h in (0.01, 0.005):
        x, lower, upper = _discretised_set(m1, m2, h)
        yl, yr = REDUCERS[method](lower, upper, x, x)
        assert abs(yl - c_left) <= h**2, h
        assert abs(yr - (10.0 - c_left)) <= h**2, h
        assert abs(yl + yr - 10.0) <= TOL


# --------------------------------------------------------------------------- oracle 3: pyit2fls


def _per_case(algorithm, f_lower, f_upper, y_left, y_right):
    """pyit2fls's convention: one (M, 4) array [y_left, y_right, f_lower, f_upper] per call."""
    return np.array([algorithm(np.c_[y_left[i], y_right[i], f_lower[i], f_upper[i]]) for i in range(len(f_lower))], float)


@pytest.mark.parametrize(
    "ours, theirs, kinds",
    [
        # pyit2fls's KM is only compared where it is defined: see the next test
        ("km", "KM_algorithm", ("generic", "ties", "type1")),
        ("eiasc", "EIASC_algorithm", KINDS),
    ],
)
def test_agrees_with_pyit2fls(ours, theirs, kinds):
    pyit2fls = pytest.importorskip("pyit2fls")
    rng = np.random.default_rng(8)
    for m in (1, 2, 3, 5, 7, 9, 12):
        for kind in kinds:
            case = _cases(rng, 25, m, kind)
            want = _per_case(getattr(pyit2fls, theirs), *case)
            yl, yr = REDUCERS[ours](*case)
            assert np.abs(yl - want[:, 0]).max() <= TOL and np.abs(yr - want[:, 1]).max() <= TOL, (m, kind)


def test_enumeration_oracle_catches_pyit2fls_km_with_unfired_rules():
    """Measured here: pyit2fls 0.9.0 KM returns NaN when a switch point leaves only zero firing
    (f_lower = 0 on the rules it puts at lower, e.g. M = 1 with f_lower = 0, or unfired rules)
    and stops early (absolute tolerance 1e-6 on y) when firings are ~1e-9."""
    pyit2fls = pytest.importorskip("pyit2fls")
    case = _cases(np.random.default_rng(14), 400, 5, "unfired_rules")
    want_l, want_r, _, _ = _oracle(*case)
    with np.errstate(invalid="ignore", divide="ignore"):
        theirs = _per_case(pyit2fls.KM_algorithm, *case)
    theirs_wrong = ~((np.abs(theirs[:, 0] - want_l) <= TOL) & (np.abs(theirs[:, 1] - want_r) <= TOL))
    yl, yr = km(*case)
    assert theirs_wrong.mean() > 0.05, theirs_wrong.mean()
    assert np.abs(yl - want_l).max() <= TOL and np.abs(yr - want_r).max() <= TOL


def test_nie_tan_agrees_with_pyit2fls():
    pyit2fls = pytest.importorskip("pyit2fls")
    case = _cases(np.random.default_rng(9), 200, 7, "generic")
    want = _per_case(pyit2fls.NT_algorithm, *case)  # its crisp output: (yl + yr) / 2
    yl, yr = nie_tan(*case)
    np.testing.assert_allclose((yl + yr) / 2, want, rtol=0, atol=TOL)


def test_enumeration_oracle_catches_pyit2fls_ekm():
    """pyit2fls's EKM is wrong in ~42 % of random M = 7 cases.  The same oracle and
    tolerance that pass our ekm must flag a substantial fraction of pyit2fls's results."""
    pyit2fls = pytest.importorskip("pyit2fls")
    case = _cases(np.random.default_rng(13), 400, 7, "generic")
    want_l, want_r, _, _ = _oracle(*case)
    theirs = _per_case(pyit2fls.EKM_algorithm, *case)
    theirs_wrong = (np.abs(theirs[:, 0] - want_l) > TOL) | (np.abs(theirs[:, 1] - want_r) > TOL)
    yl, yr = REDUCERS["ekm"](*case)
    ours_wrong = (np.abs(yl - want_l) > TOL) | (np.abs(yr - want_r) > TOL)
    assert theirs_wrong.mean() > 0.25, theirs_wrong.mean()
    assert not ours_wrong.any()


# --------------------------------------------------------------------------- bad input

GOOD = dict(f_lower=np.full((2, 3), 0.2), f_upper=np.full((2, 3), 0.5), y_left=np.zeros((2, 3)), y_right=np.ones((2, 3)))


def _with(**changes):
    return {**GOOD, **changes}


BAD_INPUTS = [
    (_with(f_lower=np.array([[0.2, -0.1, 0.2]] * 2)), "f_lower.*>= 0"),
    (_with(f_lower=np.array([[0.2, 0.6, 0.2]] * 2)), "f_lower > f_upper"),
    (_with(f_lower=np.array([[0.2, np.nan, 0.2]] * 2)), "f_lower.*finite"),
    (_with(f_upper=np.array([[0.5, np.inf, 0.5]] * 2)), "f_upper.*finite"),
    (_with(y_left=np.array([[0.0, np.nan, 0.0]] * 2)), "y_left.*finite"),
    (_with(y_right=np.array([[1.0, -np.inf, 1.0]] * 2)), "y_right.*finite"),
    (_with(y_right=np.ones((2, 4))), "mismatched shapes"),
    (_with(f_upper=np.full((3, 3), 0.5)), "mismatched shapes"),
    (_with(y_left=0.0), "y_left.*scalar"),
    (_with(f_lower=np.zeros((2, 0)), f_upper=np.zeros((2, 0)), y_left=np.zeros((2, 0)), y_right=np.zeros((2, 0))), "M >= 1"),
    (_with(y_left=[["a", "b", "c"]] * 2), "y_left.*numeric"),
]


@pytest.mark.parametrize("method", tuple(REDUCERS) + ("basis",))
@pytest.mark.parametrize("kwargs, match", BAD_INPUTS)
def test_rejects_bad_input(method, kwargs, match):
    function = basis if method == "basis" else REDUCERS[method]
    with pytest.raises(ValueError, match=match):
        function(**kwargs)


def test_basis_rejects_unknown_method():
    with pytest.raises(ValueError, match="method"):
        basis(**GOOD, method="kmm")
