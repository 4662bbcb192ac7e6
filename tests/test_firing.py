"""errata.firing (errata 11): the fuzzy basis from the log-domain firing (log-sum-exp), in the
numpy building blocks (it2exp.fuzzy.sets.RuleBase, normalisation=log_sum_exp) and in the
compiled loop (it2exp.compiled.loop.firing, log_domain).

Oracles:
- the linear firing (the default) at states inside the rule base, where it is exact to
  rounding: the basis f / Σ f is invariant under the common per-state scale the log-sum-exp
  applies, so both settings must give one basis;
- far outside the rule base, where the linear firing underflows: the basis computed from
  the same double inputs in exact rational arithmetic (fractions) and 50-digit decimals,
  the exact type reduction (20)–(21) by enumerating all 2^M corners;
- the independent numpy loop (tests/reference_loop.py) against the engine, whole closed
  loops, as tests/test_engine.py does for the default.
"""
import itertools
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
import pytest

from it2exp.compiled import evaluate, loop, simulate
from it2exp.compiled.engine import _approximator_fields
from it2exp.compose import compose
from it2exp.experiment import design
from it2exp.fuzzy import IT2Approximator, RuleBase, Type1Approximator
from test_engine import assert_close, both, prepared, relative_differences

K = 2  # outputs of the approximators here
DIGITS = 50


def rules(normalisation, grid=False):
    """The paper's 7 diagonal rules on 4 inputs (σ = 2, δ = 0.5), or a 9-rule grid on 2."""
    if grid:
        return RuleBase.from_layout(2, [-2.0, 0.0, 2.0], "grid", sigma=1.0, delta=0.3, normalisation=normalisation)
    return RuleBase.from_layout(4, np.arange(-3.0, 4.0), "diagonal", sigma=2.0, delta=0.5, normalisation=normalisation)


def approximator(kind, normalisation, grid=False):
    base = rules(normalisation, grid)
    return {"exact": lambda: IT2Approximator(base), "nie_tan": lambda: IT2Approximator(base, reducer="nie_tan"),
            "type1": lambda: Type1Approximator(base)}[kind]()


KINDS = [("exact", False), ("nie_tan", False), ("type1", False), ("exact", True), ("type1", True)]


def far_states(n_inputs, count, seed):
    """States 30–60 in magnitude on each input (random signs), 27–57 from the nearest centre:
    largest log-firing −350 or below (to about −2000), so that the linear firing of most is
    subnormal (below −708) or 0 (below −745)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(30.0, 60.0, (count, n_inputs)) * rng.choice([-1.0, 1.0], (count, n_inputs))


def subnormal_states(base, count):
    """`count` states on the diagonal x = t (1, …, 1) where the largest linear upper firing is
    subnormal (0 < f < the smallest normal float): ξ then has a few significant bits."""
    x = np.arange(10.0, 100.0, 0.01)[:, None] * np.ones(base.n_inputs)
    largest = RuleBase(base.centres, base.sigma, base.delta).firing_interval(x)[1].max(axis=-1)
    band = x[(largest > 0) & (largest < np.finfo(float).tiny)]
    return band[np.linspace(0, len(band) - 1, count).astype(int)]


def underflowed(linear, x):
    """The states at which the linear firing's largest upper firing is subnormal or 0."""
    return linear.rules.firing_interval(x)[1].max(axis=-1) < np.finfo(float).tiny


def outside(base, seed):
    """Far states (firing 0) and subnormal-band states, 16 in all."""
    return np.concatenate([far_states(base.n_inputs, 12, seed), subnormal_states(base, 4)])


# ----------------------------------------------------------------------------- the exact oracle


def exact_firing(base, x, type1):
    """(f_lower, f_upper) of (17)–(19) at one state, as 50-digit decimals, from the doubles x,
    c, σ, δ in exact rational arithmetic up to the exponential."""
    lower, upper = [], []
    with localcontext() as context:
        context.prec = DIGITS
        for centre, sigma, delta in zip(base.centres, np.broadcast_to(base.sigma, base.centres.shape),
                                        np.broadcast_to(base.delta, base.centres.shape)):
            log_lower = log_upper = Fraction(0)
            for x_k, c, s, d in zip(x, centre, sigma, delta):
                distance, s, d = abs(Fraction(x_k) - Fraction(c)), Fraction(s), Fraction(0 if type1 else d)
                log_lower -= ((distance + d) / s) ** 2 / 2
                log_upper -= (max(distance - d, Fraction(0)) / s) ** 2 / 2
            for out, log in ((lower, log_lower), (upper, log_upper)):
                out.append((Decimal(log.numerator) / Decimal(log.denominator)).exp())
    return lower, upper


def exact_basis(base, x, theta, kind):
    """(values (K,), regressor (K, p)) at one state by (22)–(28) in 50-digit decimals: the
    type-1 / Nie–Tan basis, or the exact type reduction by every corner of (20)–(21)."""
    lower, upper = exact_firing(base, x, type1=kind == "type1")
    M = len(upper)
    with localcontext() as context:
        context.prec = DIGITS
        if kind != "exact":
            f = upper if kind == "type1" else [a + b for a, b in zip(lower, upper)]
            xi = [f_k / sum(f) for f_k in f]
            basis = xi if kind == "type1" else [v / 2 for v in xi + xi]  # (24): w [ξ; ξ], w = 1/2
            values = [float(sum(Decimal(t) * v for t, v in zip(row, basis))) for row in theta]
            return np.array(values), np.array([[float(v) for v in basis]] * len(theta))
        values, regressor = [], []
        corners = [[u if pick else lo for pick, lo, u in zip(picks, lower, upper)]
                   for picks in itertools.product((False, True), repeat=M)]
        for row in theta:
            ends = []
            for y, best in ((row[:M], min), (row[M:], max)):
                y = [Decimal(v) for v in y]
                f = best(corners, key=lambda f: sum(a * b for a, b in zip(y, f)) / sum(f))  # (20)-(21)
                ends.append((sum(a * b for a, b in zip(y, f)) / sum(f), [f_k / sum(f) for f_k in f]))
            values.append(float((ends[0][0] + ends[1][0]) / 2))  # (24), w = 1/2
            regressor.append([float(v / 2) for v in ends[0][1] + ends[1][1]])
    return np.array(values), np.array(regressor)


# ----------------------------------------------------------------------------- (a) inside the rule base


@pytest.mark.parametrize("kind,grid", KINDS)
def test_log_sum_exp_leaves_the_basis_unchanged_inside_the_rule_base(kind, grid):
    """ξ = f / Σ f is invariant under the per-state scale exp(−max log f_upper): at states
    where the linear firing is exact to rounding both settings give one basis, in the numpy
    building blocks and in the compiled loop."""
    linear, log_sum_exp = approximator(kind, "linear", grid), approximator(kind, "log_sum_exp", grid)
    rng = np.random.default_rng(7)
    x = rng.normal(0.0, 2.0, (400, linear.n_inputs))
    theta = rng.normal(size=(400, K, linear.n_params))
    for run in (lambda a: a.evaluate(x, theta), lambda a: evaluate(a, x, theta)):
        (values, regressor), (want_values, want_regressor) = run(log_sum_exp), run(linear)
        np.testing.assert_allclose(values, want_values, rtol=0, atol=1e-12 * np.abs(want_values).max())
        np.testing.assert_allclose(regressor, want_regressor, rtol=0, atol=1e-12)


def test_log_sum_exp_firing_is_the_linear_firing_over_its_largest_upper_firing():
    """Inside the rule base: f_lsе = f_linear / max f_upper, rule by rule, to rounding."""
    x = np.random.default_rng(3).normal(0.0, 2.0, (200, 4))
    lower, upper = rules("linear").firing_interval(x)
    scale = upper.max(axis=-1, keepdims=True)
    got_lower, got_upper = rules("log_sum_exp").firing_interval(x)
    np.testing.assert_allclose(got_upper, upper / scale, rtol=1e-13)
    np.testing.assert_allclose(got_lower, lower / scale, rtol=1e-13)
    assert np.array_equal(got_upper.max(axis=-1), np.ones(len(x)))


# ----------------------------------------------------------------------------- (b) outside it


@pytest.mark.parametrize("kind,grid", [("nie_tan", False), ("type1", False), ("type1", True)])
def test_far_from_the_rule_base_log_sum_exp_keeps_every_digit_of_the_shared_basis(kind, grid):
    """Far outside the rule base, where the linear firing underflows (subnormal or 0, so the
    linear ξ has a few bits or is the unfired 1/M), the log-sum-exp basis is the exact one
    to 1e-12 relative, entry by entry (entries down to ~1e-196), in both implementations."""
    log_sum_exp, linear = approximator(kind, "log_sum_exp", grid), approximator(kind, "linear", grid)
    x = outside(log_sum_exp.rules, seed=5)
    theta = np.random.default_rng(6).normal(size=(len(x), K, log_sum_exp.n_params))
    want = [exact_basis(log_sum_exp.rules, x_i, theta_i, kind) for x_i, theta_i in zip(x, theta)]
    want_values, want_regressor = np.array([w[0] for w in want]), np.array([w[1] for w in want])
    assert want_regressor.min() > 1e-300  # every entry is a normal float: relative error is meaningful
    for run in (lambda a: a.evaluate(x, theta), lambda a: evaluate(a, x, theta)):
        values, regressor = run(log_sum_exp)
        np.testing.assert_allclose(regressor, want_regressor, rtol=1e-12, atol=0)
        # θᵀξ with Σ ξ = 1 (w = 1/2 for each side): within 1e-12 max |θ| when ξ is within 1e-12 relative
        np.testing.assert_allclose(values, want_values, rtol=0, atol=1e-12 * np.abs(theta).max())
        linear_error = np.abs(run(linear)[1] - want_regressor) / want_regressor
        assert (linear_error.max(axis=(1, 2))[underflowed(linear, x)] > 1e-3).all()  # what the switch fixes


def test_far_from_the_rule_base_the_exact_reduction_is_the_enumerated_one():
    """The exact reducer's ends (20)–(21) and basis (22)–(23) from the log-sum-exp firing of
    the numpy building blocks against every corner in 50-digit decimals, far outside the
    rule base; with the linear firing they are off."""
    log_sum_exp, linear = approximator("exact", "log_sum_exp"), approximator("exact", "linear")
    x = outside(log_sum_exp.rules, seed=9)
    theta = np.random.default_rng(10).normal(size=(len(x), K, log_sum_exp.n_params))
    want = [exact_basis(log_sum_exp.rules, x_i, theta_i, "exact") for x_i, theta_i in zip(x, theta)]
    want_values, want_regressor = np.array([w[0] for w in want]), np.array([w[1] for w in want])
    values, regressor = log_sum_exp.evaluate(x, theta)
    np.testing.assert_allclose(values, want_values, rtol=1e-12)
    np.testing.assert_allclose(regressor, want_regressor, rtol=0, atol=1e-12)
    linear_error = np.max(np.abs(linear.evaluate(x, theta)[1] - want_regressor), axis=(1, 2))
    assert (linear_error[underflowed(linear, x)] > 1e-3).all()


@pytest.mark.xfail(strict=True, reason="loop.exact_basis stalls at a corner that is not the optimum when the "
                   "fired rules' weights differ by more than 1/ε (ERRATA 11)")
def test_far_from_the_rule_base_the_loops_exact_reduction_is_the_enumerated_one():
    """The compiled exact reducer on the same far states. Its Karnik–Mendel/Dinkelbach
    iteration gives f_upper to the rules with y ≤ t: when the optimum's corner differs from
    the current one only by a rule whose y equals t, with every other weight below
    ε × that rule's, the new average rounds to t and the iteration stops there."""
    log_sum_exp = approximator("exact", "log_sum_exp")
    x = far_states(4, 8, seed=9)
    theta = np.random.default_rng(10).normal(size=(len(x), K, log_sum_exp.n_params))
    want_values = np.array([exact_basis(log_sum_exp.rules, x_i, theta_i, "exact")[0] for x_i, theta_i in zip(x, theta)])
    np.testing.assert_allclose(evaluate(log_sum_exp, x, theta)[0], want_values, rtol=1e-12)


# ----------------------------------------------------------------------------- (c) the two loops


@pytest.mark.parametrize("kind,grid", KINDS)
def test_the_loops_firing_follows_the_switch_as_the_building_blocks_do(kind, grid):
    """loop.approximate with log_firing against the approximators' evaluate with
    normalisation=log_sum_exp, at states inside and (for the shared bases) outside the rule
    base, to 1e-12 of the values' scale."""
    a = approximator(kind, "log_sum_exp", grid)
    rng = np.random.default_rng(11)
    x = rng.normal(0.0, 2.0, (300, a.n_inputs))
    if kind != "exact":  # see the xfail above: the exact reducer differs far out
        x[:100] = far_states(a.n_inputs, 100, seed=12)
    theta = rng.normal(size=(300, K, a.n_params))
    (values, regressor), (want_values, want_regressor) = evaluate(a, x, theta), a.evaluate(x, theta)
    np.testing.assert_allclose(values, want_values, rtol=0, atol=1e-12 * np.abs(want_values).max())
    np.testing.assert_allclose(regressor, want_regressor, rtol=0, atol=1e-12)


@pytest.mark.parametrize("overrides", [
    ["experiment=case1", "approximator=it2", "controller=iait2f"],
    ["experiment=case1", "approximator=it2", "controller=baseline"],
    ["experiment=case3", "approximator=type1", "controller=iait2f"]])
def test_engine_and_reference_loop_agree_with_the_switch_on(overrides):
    """The whole closed loop over 1 s, as tests/test_engine.py checks the default: the
    reference loop follows the switch through the building blocks, the engine through
    Controller.log_firing."""
    reference, engine = both(overrides + ["errata.firing=log_sum_exp"])
    assert_close(reference, engine)


STABLE = [[f"experiment={case}", f"approximator={approximator}", "controller=iait2f"]
          for case in ("case1", "case2", "case3") for approximator in ("it2", "type1")]


@pytest.mark.slow
@pytest.mark.parametrize("overrides", STABLE, ids=lambda o: "-".join(x.split("=")[1] for x in o))
def test_the_switch_leaves_the_stable_cells_unchanged_over_the_full_horizon(overrides):
    """The stable cells (the IAIT2F loops never leave the rule base) in the engine, 3 seeds
    over the paper's 20 s: every dataset of Result (traces, IAE, IAU, flags) under
    errata.firing=log_sum_exp within 1e-9 of the default's, relative to its largest magnitude
    (benchmarks/firing_divergence.py measured ≤ 1.4e-14). The oracle is the linear firing,
    exact to rounding where no firing underflows."""
    linear, log_sum_exp = (prepared(overrides + extra, seeds=(0, 1, 2), horizon=20.0)
                           for extra in ([], ["errata.firing=log_sum_exp"]))
    assert [_approximator_fields(args[1].approximator)["log_firing"] for args in (linear, log_sum_exp)] == [False, True]
    a, b = simulate(*linear), simulate(*log_sum_exp)
    assert not a.diverged.any() and not b.diverged.any()
    differences = relative_differences(a, b)
    worst = max(differences, key=differences.get)
    assert differences[worst] <= 1e-9, f"{worst}: relative difference {differences[worst]:.3g}"


def test_the_config_switch_reaches_both_loops():
    cfg = compose(["errata.firing=log_sum_exp"])
    rules_of_design = design(cfg).controller.approximator.rules
    assert rules_of_design.normalisation == "log_sum_exp"
    assert _approximator_fields(design(cfg).controller.approximator)["log_firing"] is True
    assert _approximator_fields(design(compose([])).controller.approximator)["log_firing"] is False


# ----------------------------------------------------------------------------- the unfired convention


@pytest.mark.parametrize("log_domain", [False, True])
def test_unfired_and_nan_states_in_the_loops_firing(log_domain):
    """No rule fires even in the log domain only at an infinite state (every log-firing
    −inf): unit firing (ξ = 1/M), as with linear firing. A NaN state stays NaN (a diverging
    run must show as one). A finite far state is unit firing only in the linear setting."""
    base = rules("linear")
    M, n = base.centres.shape
    x = np.array([[np.inf, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 0.0], [200.0] * 4]).T.copy()
    lower, upper, shift = np.empty((M, 3)), np.empty((M, 3)), np.empty(3)
    shape = base.centres.shape
    loop.firing(loop.IT2_EXACT, log_domain, x, 0, base.centres, np.broadcast_to(base.delta, shape).copy(),
                np.broadcast_to(base.sigma, shape).copy(), lower, upper, shift)
    assert np.array_equal(upper[:, 0], np.ones(M)) and np.array_equal(lower[:, 0], np.ones(M))
    assert np.isnan(upper[:, 1]).all() and np.isnan(lower[:, 1]).all()
    assert (upper[:, 2].max() == 1.0) and (np.array_equal(upper[:, 2], np.ones(M)) != log_domain)


@pytest.mark.parametrize("normalisation", ["linear", "log_sum_exp"])
def test_unfired_and_nan_states_in_the_building_blocks(normalisation):
    a = approximator("type1", normalisation)
    x = np.array([[np.inf, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 0.0]])
    _, regressor = a.evaluate_unchecked(x, np.ones((2, K, a.n_params)))
    assert np.array_equal(regressor[0], np.full((K, a.n_params), 1.0 / a.n_params))
    assert np.isnan(regressor[1]).all()


def test_an_unknown_normalisation_is_refused_by_name():
    with pytest.raises(ValueError, match="normalisation must be one of linear, log_sum_exp"):
        RuleBase.from_layout(4, [0.0], "diagonal", sigma=2.0, delta=0.5, normalisation="log")


def test_nie_tan_keeps_a_least_subnormal_firing():
    """Linear firing whose largest value is the least subnormal (4.9e-324): halving it for
    f_mid would round it to 0 and give ξ = 0/0; the basis must stay a finite partition of 1."""
    a = approximator("nie_tan", "linear")
    x = subnormal_states(a.rules, 4)[-1:]
    assert a.rules.firing_interval(x)[1].max() == np.nextafter(0.0, 1.0)
    regressor = a.evaluate(x, np.ones((1, K, a.n_params)))[1]
    assert np.isfinite(regressor).all()
    np.testing.assert_allclose(regressor.sum(axis=-1), 1.0, rtol=1e-15)
