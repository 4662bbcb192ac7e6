"""The compiled engine (it2exp.compiled) pinned to the numpy reference (it2exp.sim.simulate).

Oracle: the reference itself, on the same plant, controller, scenario and initial state.
Every dataset of Result must agree to RTOL = 1e-9 relative to the dataset's largest
magnitude, with the same NaN pattern (diverged runs) and the same diverged flags and times.
Measured when this was written: every dataset of every case below is bit-identical
(the kernels repeat numpy's operations in numpy's order and call numpy's own exp, expm1
and power loops; so are the paper's 12 cells over the full 20 s). The tolerance leaves
room for a CPU whose OpenBLAS rounds the 2×2 solve differently.

Horizons are 1 s (two steps for the pendulum's and the belt's fuzzy loops): loops near
divergence amplify last-bit differences exponentially (case 3 with the baseline
controller: numpy against numpy with x0 moved by one ulp departs by O(10) at t = 3.5 s;
the belt's fuzzy loop by 1e-10 within 0.03 s), so an engine that rounds differently
anywhere could not agree there for long.

The arithmetic helpers are also checked bit for bit against numpy on random data.
"""
import dataclasses
import os

import numpy as np
import pytest

from it2exp.compiled import kernels, simulate_compiled
from it2exp.compose import compose
from it2exp.delay import NoDelay
from it2exp.experiment import _scenario, design, run_batch
from it2exp.plants import PLANTS, Robot2Dof
from it2exp.sim import Result, simulate

RTOL = 1e-9


def prepared(overrides, seeds=(0,)):
    """(plant, controller, scenario, settings, x0, x_hat0, Theta0) as run_batch builds them."""
    cfg = compose(["sim.horizon=1"] + list(overrides))
    d = design(cfg)
    scenario, x0, x_hat0, plant = _scenario(cfg, d, list(seeds))
    Theta0 = np.broadcast_to(d.Theta0, (len(seeds),) + d.Theta0.shape).copy()
    return plant, d.controller, scenario, d.settings, x0, x_hat0, Theta0


def both(overrides, seeds=(0,)):
    args = prepared(overrides, seeds)
    return simulate(*args), simulate_compiled(*args)


def relative_differences(reference, compiled):
    """{dataset: max |Δ| / max |reference|}, after checking shapes, NaN patterns and flags."""
    out = {}
    for field in dataclasses.fields(Result):
        a, b = np.asarray(getattr(reference, field.name)), np.asarray(getattr(compiled, field.name))
        assert a.shape == b.shape, field.name
        if a.dtype == bool:
            assert np.array_equal(a, b), field.name
            continue
        assert np.array_equal(np.isnan(a), np.isnan(b)), f"{field.name}: NaN patterns differ"
        finite = ~np.isnan(a)
        scale = np.abs(a[finite]).max(initial=0.0)
        difference = np.abs(a[finite] - b[finite]).max(initial=0.0)
        out[field.name] = difference / scale if scale else difference
    return out


def assert_same(reference, compiled):
    differences = relative_differences(reference, compiled)
    worst = max(differences, key=differences.get)
    assert differences[worst] <= RTOL, f"{worst}: relative difference {differences[worst]:.3g} > {RTOL}"


@pytest.mark.parametrize("controller", ["iait2f", "baseline"])
@pytest.mark.parametrize("approximator", ["it2", "type1"])
@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_paper_cases_match_the_reference(case, approximator, controller):
    reference, compiled = both([f"experiment={case}", f"approximator={approximator}", f"controller={controller}"])
    assert not reference.diverged.any()
    assert_same(reference, compiled)


EXACT_MODEL = ["controller.nominal=exact", "controller.regularization=none", "controller.gamma1=0",
               "controller.gamma2=0"]


@pytest.mark.parametrize("name", sorted(PLANTS))
@pytest.mark.parametrize("model, horizon", [("exact", 1.0), ("fuzzy", 0.02)])
def test_every_plant_with_delay_and_hysteresis_matches_the_reference(name, model, horizon):
    """Exact model (F₀₁ = F, G₀ = G, no adaptation) over 1 s; the fuzzy loop over two steps:
    for the pendulum and the belt, numpy itself departs from a run with x0 moved by one ulp
    by 1e-10 within 0.03 s (belt) and by O(1) within 0.3 s."""
    last = len(PLANTS[name].relative_degrees) - 1  # the last drift channel is delayed
    overrides = [f"plant={name}", "delay=paper", f"delay.channels=[{last}]", "hysteresis=case3",
                 f"sim.horizon={horizon}"] + (EXACT_MODEL if model == "exact" else [])
    reference, compiled = both(overrides)
    assert_same(reference, compiled)


def projection_radii():
    """D₁, D₂ at 0.9 of the initial norms, so the projection (46)-(47) acts."""
    Theta0 = design(compose(["experiment=case3"])).Theta0
    return [f"controller.D1={0.9 * np.linalg.norm(Theta0[:2])}", f"controller.D2={0.9 * np.linalg.norm(Theta0[2:])}"]


@pytest.mark.parametrize("variant", [
    ["sim.method=zoh"],
    ["approximator.reducer=nie_tan"],
    ["approximator.half=false"],
    ["controller.regularization=none"],
    ["controller.nominal=exact"],
    ["errata.adapt_sign=printed"],
    ["errata.drift_sign=eq65"],
    ["delay=constant"],
    ["delay.negative=clip"],
    ["hysteresis=fig1"],
    ["sim.record_every=5"],
    ["approximator.sigma=1.7"],  # not a power of two: the firing divides (σ = 2 multiplies)
    "projection",
], ids=lambda v: v if isinstance(v, str) else v[0])
def test_case3_variants_match_the_reference(variant):
    overrides = projection_radii() if variant == "projection" else variant
    reference, compiled = both(["experiment=case3"] + overrides)
    assert_same(reference, compiled)


@pytest.mark.parametrize("disturbance", ["sinusoids", "bandlimited"])
def test_disturbance_noise_and_per_run_plants_match_the_reference(disturbance):
    overrides = ["experiment=case3", f"disturbance={disturbance}", "disturbance.amplitude=0.5",
                 "disturbance.noise_std=0.001", "plant.x0_noise_std=0.05", "+plant.uncertainty.me=0.1",
                 "+plant.uncertainty.lce=0.1"]
    reference, compiled = both(overrides, seeds=(0, 1, 2))
    assert not np.array_equal(reference.y[0], reference.y[1])  # the runs do differ
    assert_same(reference, compiled)


def test_a_diverging_run_diverges_at_the_same_step():
    """errata.kc=printed with the exact model: A − BK_Cᵀ is unstable, the run leaves the bound."""
    reference, compiled = both(["errata.kc=printed", "controller.nominal=exact"])
    assert reference.diverged.all() and compiled.diverged.all()
    assert np.array_equal(reference.diverged_time, compiled.diverged_time)
    assert_same(reference, compiled)  # includes the NaN pattern after the divergence


PER_RUN = ["experiment=case3", "disturbance=sinusoids", "disturbance.amplitude=0.5", "disturbance.noise_std=0.001",
           "plant.x0_noise_std=0.05", "+plant.uncertainty.me=0.1"]


@pytest.mark.parametrize("seeds, checked", [
    ((3, 1, 7), (0, 1, 2)),  # fewer than engine.WIDE_MIN: one lane at a time
    (tuple(range(20)), (0, 19)),  # one block of LANES lanes, 20 of them live
    (tuple(range(66)), (0, 63, 64, 65)),  # a full block, then 2 runs alone
], ids=["narrow", "padded-block", "full-block"])
def test_a_batch_gives_every_run_the_bits_it_gets_alone(seeds, checked):
    """Whichever lane width and lane a run gets, its bits are those of the run alone (width 1)."""
    from it2exp.compiled.engine import WIDE_MIN

    assert (len(seeds) >= WIDE_MIN) == (len(seeds) > 3)
    batch = simulate_compiled(*prepared(PER_RUN, seeds))
    for i in checked:
        seed = seeds[i]
        single = simulate_compiled(*prepared(PER_RUN, (seed,)))
        for field in dataclasses.fields(Result):
            value = getattr(batch, field.name)
            per_run = value if field.name in ("t", "y_ref") else value[i:i + 1]
            assert np.array_equal(per_run, getattr(single, field.name), equal_nan=True), (seed, field.name)


@pytest.mark.parametrize("overrides", [PER_RUN, ["errata.kc=printed", "controller.nominal=exact",
                                                   "plant.x0_noise_std=0.05"]], ids=["per-run", "diverging"])
def test_a_block_of_lanes_matches_the_reference(overrides):
    """20 runs in one block of LANES lanes (differing x0, plant, noise; or each leaving the
    bound at its own step) against the numpy reference's batch."""
    reference, compiled = both(overrides, seeds=tuple(range(20)))
    if "errata.kc=printed" in overrides:
        assert reference.diverged.all() and len(set(reference.diverged_time)) > 1  # frozen at different steps
    assert_same(reference, compiled)


def test_run_batch_with_engine_numba_gives_the_reference_results():
    overrides = ["experiment=case3", "sim.horizon=1"]
    reference = run_batch(compose(overrides), [0])[0]
    compiled = run_batch(compose(overrides + ["sim.engine=numba"]), [0])[0]
    assert compiled["status"] == reference["status"] == "ok"
    for group in ("datasets", "metrics"):
        for name, value in reference[group].items():
            np.testing.assert_allclose(compiled[group][name], value, rtol=RTOL, atol=RTOL * np.abs(value).max())


# ----------------------------------------------------------------------------- unsupported parts
class CustomArm(Robot2Dof):
    """A plant class with no kernel (a subclass may change the model)."""


@dataclasses.dataclass(frozen=True)
class CustomDelay(NoDelay):
    pass


def test_parts_without_a_kernel_raise_not_implemented_naming_them():
    plant, controller, scenario, settings, x0, x_hat0, Theta0 = prepared(["experiment=case2"])
    args = (controller, scenario, settings, x0, x_hat0, Theta0)
    with pytest.raises(NotImplementedError, match="CustomArm"):
        simulate_compiled(CustomArm(), *args)
    with pytest.raises(NotImplementedError, match="CustomDelay"):
        simulate_compiled(plant, controller, dataclasses.replace(scenario, delay=CustomDelay()), *args[2:])
    with pytest.raises(NotImplementedError, match="approximator"):
        simulate_compiled(plant, dataclasses.replace(controller, approximator=object()), *args[1:])
    with pytest.raises(NotImplementedError, match="nominal model"):
        simulate_compiled(plant, dataclasses.replace(controller, nominal_drift=lambda x: 0 * x[:, :2]), *args[1:])


# ----------------------------------------------------------------------------- arithmetic, bit for bit
def random_terms(rng, n):
    return rng.standard_normal(n) * 10.0 ** rng.integers(-6, 6, n)


def test_pairwise_and_einsum_sums_are_numpys_bit_for_bit():
    rng = np.random.default_rng(0)
    for n in list(range(1, 300)) + [1000, 4802]:
        a, b = random_terms(rng, n), random_terms(rng, n)
        assert kernels.np_sum(a, n) == np.sum(a), n
        assert kernels.einsum_dot(a, 0, b, 0, n) == np.einsum("i,i->", a, b), n
        assert kernels.einsum_total(a, 0, n) == np.einsum("i->", a), n
    a = random_terms(rng, 40)
    assert kernels.einsum_dot(a, 3, a, 20, 17) == np.einsum("i,i->", a[3:20], a[20:37])


@pytest.mark.parametrize("width", [1, kernels.LANES])
def test_lane_sums_are_numpys_in_every_lane(width):
    """lane_total, lane_dot, lane_sum_of_products: in every lane of a block, what einsum and np.sum give for that column."""
    rng = np.random.default_rng(width)
    lanes, acc, out = (False,) * width, np.empty((8, width)), np.empty((1, width))
    column = lambda x, l: np.ascontiguousarray(x[:, l])  # noqa: E731  (numpy's contiguous loops, as the engine's rows)
    for n in list(range(1, 140)) + [300]:
        a, b = (rng.standard_normal((n + 2, width)) * 10.0 ** rng.integers(-6, 6, (n + 2, width)) for _ in range(2))
        kernels.lane_total(lanes, a, 2, n, out, 0, acc)
        assert np.array_equal(out[0], [np.einsum("i->", column(a[2:], l)) for l in range(width)]), n
        kernels.lane_dot(lanes, a, 1, b, 2, n, out, 0, acc)
        assert np.array_equal(out[0], [np.einsum("i,i->", column(a[1:n + 1], l), column(b[2:], l))
                                       for l in range(width)]), n
        kernels.lane_sum_of_products(lanes, a, 2, b, 1, n, out, 0, acc, np.empty(n))
        assert np.array_equal(out[0], [np.sum(column(a[2:], l) * column(b[1:n + 1], l)) for l in range(width)]), n


@pytest.mark.parametrize("count", range(1, 13))
def test_sorting_network_sorts_every_zero_one_sequence(count):
    """Batcher's network on `count` items: by the 0-1 principle (Knuth 5.3.4), a comparator
    network sorts every input if it sorts the 2^count sequences of zeros and ones; checked
    exhaustively here, as numpy's sort orders them. Its size is the textbook one for
    2, 4, 8 items (1, 5, 19 comparators) and, for 7, the optimum 16."""
    network = kernels.sorting_network(count)
    assert network.shape[1] == 2 and np.all(network[:, 0] < network[:, 1]) and np.all(network[:, 1] < count)
    sequences = ((np.arange(2 ** count)[:, None] >> np.arange(count)) & 1).astype(float)
    values = sequences.copy()
    for j, k in network:
        low, high = np.minimum(values[:, j], values[:, k]), np.maximum(values[:, j], values[:, k])
        values[:, j], values[:, k] = low, high
    assert np.array_equal(values, np.sort(sequences, axis=1))
    assert len(network) == {2: 1, 4: 5, 7: 16, 8: 19}.get(count, len(network))


def test_the_register_sort_is_batchers_network_for_its_eight_rows():
    """_sorted_scan_in_registers spells its compare-exchanges out (registers take literal
    indices): they are sorting_network(8), pair for pair and in order, so the 0-1 test above
    covers them; each exchanges y and w of the same two rows."""
    import inspect
    import re

    source = inspect.getsource(kernels._sorted_scan_in_registers.py_func)
    calls = re.findall(r"y(\d), w(\d), y(\d), w(\d) = _exchange\(y(\d), w(\d), y(\d), w(\d)\)", source)
    assert all(len({call[i] for i in (0, 1, 4, 5)}) == 1 and len({call[i] for i in (2, 3, 6, 7)}) == 1 for call in calls)
    assert [[int(call[0]), int(call[2])] for call in calls] == kernels.sorting_network(kernels.REGISTER_RULES).tolist()


def numba_solve(matrix, rhs):
    lu, pivots, x = matrix.copy(), np.empty(len(rhs), dtype=np.int64), rhs.copy()
    regular = kernels.lu_factor(lu, pivots)
    invertible = kernels.gain_is_invertible(lu, regular)
    kernels.lu_solve(lu, pivots, x)
    return x, invertible


@pytest.mark.parametrize("m", [1, 2])
def test_gain_solve_is_numpys_linalg_solve_bit_for_bit(m):
    rng = np.random.default_rng(m)
    for _ in range(2000):
        G = rng.standard_normal((m, m)) * 10.0 ** rng.uniform(-3, 3)
        v = rng.standard_normal(m)
        for matrix, rhs in ((G.T @ G + 1e-2 * np.eye(m), G.T @ v), (G, v)):  # Tikhonov and plain
            x, invertible = numba_solve(matrix, rhs)
            assert np.array_equal(x, np.linalg.solve(matrix, rhs[:, None])[:, 0]), (matrix, rhs)
            assert invertible == (abs(np.linalg.det(matrix)) > 1e-300)
    assert not numba_solve(np.zeros((m, m)), np.ones(m))[1]


def _awkward_gains():
    """2×2 matrices where the solve's branches and the |det| > 1e-300 test are decided by
    the last bits: tied pivots, zero pivots, singular, det just above and below 1e-300,
    one tiny pivot with a large one, subnormal, non-finite, signed zeros."""
    nan, inf, tiny = np.nan, np.inf, 5e-324
    return np.array([
        [[1.0, 2.0], [-1.0, 3.0]], [[2.0, 1.0], [2.0, 5.0]], [[0.0, 1.0], [1.0, 0.0]], [[0.0, 1.0], [0.0, 2.0]],
        [[1.0, 2.0], [2.0, 4.0]], [[0.0, 0.0], [0.0, 0.0]], [[1e-150, 0.0], [0.0, 0.5e-150]],
        [[1e-150, 0.0], [0.0, 2e-150]], [[1e-160, 0.0], [0.0, 1e-160]], [[1e-200, 0.0], [0.0, 1e150]],
        [[tiny, 0.0], [0.0, 1.0]], [[inf, 1.0], [1.0, 1.0]], [[nan, 1.0], [1.0, 1.0]], [[1.0, 1.0], [1.0, -inf]],
        [[-0.0, 1.0], [1.0, -0.0]], [[1e300, 1e300], [1e-300, 1.0]], [[3.0, 1e-17], [3.0, -1e-17]],
    ])


@pytest.mark.parametrize("epsilon", [None, 1e-2, 1e-8])
@pytest.mark.parametrize("lanes", ["narrow", "wide"])
def test_lane_gain_solve_is_the_controllers_solve_gain_bit_for_bit(epsilon, lanes):
    """The 2×2 solve of the engine's lanes (selects, not branches) against the numpy reference
    Controller.solve_gain (np.linalg.solve and det): the same u, NaN where it refuses."""
    from it2exp.compiled.engine import NARROW, WIDE

    controller = dataclasses.replace(design(compose([])).controller, epsilon=epsilon)
    rng = np.random.default_rng(7)
    random = rng.standard_normal((3000, 2, 2)) * 10.0 ** rng.uniform(-3, 3, (3000, 1, 1))
    G = np.concatenate([_awkward_gains(), random])
    v = rng.standard_normal((len(G), 2)) * 10.0 ** rng.uniform(-3, 3, (len(G), 1))
    v[:3] = [[np.nan, 1.0], [0.0, -0.0], [1e300, -1e300]]
    with np.errstate(over="ignore", invalid="ignore"):  # GᵀG of the 1e300 rows overflows, as it may
        expected = controller.solve_gain(G, v)
    u = np.empty((2, len(G)))
    kernels.solve_gain_batch(np.ascontiguousarray(G.transpose(1, 2, 0)), np.ascontiguousarray(v.T),
                             epsilon is not None, 0.0 if epsilon is None else epsilon, u,
                             NARROW if lanes == "narrow" else WIDE)
    assert np.array_equal(u.T, expected, equal_nan=True)
    assert np.isnan(expected).any() and np.isfinite(expected).any()  # both outcomes are exercised
    if epsilon is None:
        refused = np.isnan(expected[:len(_awkward_gains())]).any(axis=1)
        # row 0 by its NaN right-hand side; then singular, |det| ≤ 1e-300, subnormal and non-finite matrices
        assert refused.tolist() == [True, False, False, True, True, True, True, False, True, False, True, True, True,
                                    True, False, False, False]


def test_the_vector_width_setting(monkeypatch):
    """IT2EXP_VECTOR_BITS: 512 (default) asks numba for 512-bit vectors where the CPU has
    AVX-512F, 256 leaves LLVM's default, a user's NUMBA_CPU_FEATURES wins, anything else
    is refused naming the variable (monkeypatch restores the environment afterwards)."""
    import llvmlite.binding as llvm

    from it2exp.compiled._target import VECTOR_BITS, configure_vector_width

    monkeypatch.setenv(VECTOR_BITS, "128")
    with pytest.raises(ValueError, match="IT2EXP_VECTOR_BITS='128'.*256 or 512"):
        configure_vector_width()
    monkeypatch.delenv("NUMBA_CPU_FEATURES", raising=False)
    monkeypatch.setenv(VECTOR_BITS, "256")
    configure_vector_width()
    assert "NUMBA_CPU_FEATURES" not in os.environ
    monkeypatch.delenv(VECTOR_BITS)
    configure_vector_width()
    wide = bool(llvm.get_host_cpu_features().get("avx512f"))
    assert os.environ.get("NUMBA_CPU_FEATURES", "").endswith(",-prefer-256-bit") == wide
    monkeypatch.setenv("NUMBA_CPU_FEATURES", "+sse2")
    configure_vector_width()
    assert os.environ["NUMBA_CPU_FEATURES"] == "+sse2"


def test_arrays_that_do_not_fit_the_plant_raise_value_error():
    """The kernels index unchecked, so shapes are checked before they run."""
    plant, controller, scenario, settings, x0, x_hat0, Theta0 = prepared(["experiment=case1"])
    with pytest.raises(ValueError, match="Theta0"):
        simulate_compiled(plant, controller, scenario, settings, x0, x_hat0, Theta0[:, :, :-1])
    with pytest.raises(ValueError, match="x_hat0"):
        simulate_compiled(plant, controller, scenario, settings, x0, x_hat0[:, :-1], Theta0)


# ----------------------------------------------------------------------------- approximators, bit for bit
def approximators():
    from it2exp.fuzzy import IT2Approximator, RuleBase, Type1Approximator

    rules = RuleBase.from_layout(4, np.linspace(-3.0, 3.0, 7), "diagonal", sigma=2.0, delta=0.5)
    other = RuleBase.from_layout(4, np.linspace(-3.0, 3.0, 7), "diagonal", sigma=1.7, delta=0.5)
    return [IT2Approximator(rules), IT2Approximator(rules, reducer="nie_tan", half=False), Type1Approximator(rules),
            IT2Approximator(other)]


def exact_approximator(rules: int):
    from it2exp.fuzzy import IT2Approximator, RuleBase

    return IT2Approximator(RuleBase.from_layout(4, np.linspace(-3.0, 3.0, rules), "diagonal", sigma=2.0, delta=0.5))


@pytest.mark.parametrize("index", [0, 1, 2, 3, 4, 5, 6, 7],
                         ids=["it2-exact", "it2-nie-tan-w1", "type1", "it2-sigma-1.7",
                              "it2-exact-1-rule", "it2-exact-3-rules", "it2-exact-8-rules", "it2-exact-11-rules"])
def test_evaluate_compiled_is_the_approximators_evaluate_bit_for_bit(index):
    """Also the exact reducer's two paths: up to kernels.REGISTER_RULES rules sorted in
    registers (1 and 3 rules: padded rows; 7 and 8), more (11) sorted in the arrays."""
    from it2exp.compiled import evaluate_compiled

    approximator = approximators()[index] if index < 4 else exact_approximator((1, 3, 8, 11)[index - 4])
    rng = np.random.default_rng(index)
    x = rng.normal(0.0, 2.0, (500, 4))
    x[:5] = 60.0  # every rule's firing underflows to 0: the uniform basis
    theta = rng.normal(size=(500, 6, approximator.n_params))
    theta[5:50] = np.round(theta[5:50])  # tied consequents, as the paper's initial values
    for got, want in zip(evaluate_compiled(approximator, x, theta), approximator.evaluate(x, theta)):
        assert got.shape == want.shape and np.array_equal(got, want)
    # leading axes broadcast as in evaluate: one theta for a (2, 3) grid of states
    grid, one = x[:6].reshape(2, 3, 4), theta[0]
    for got, want in zip(evaluate_compiled(approximator, grid, one), approximator.evaluate(grid, one)):
        assert got.shape == want.shape and np.array_equal(got, want)


def test_a_product_replaces_the_division_by_sigma_only_where_the_bits_agree():
    """reciprocal_if_exact(σ): a product by 1/σ only for powers of two with a finite
    reciprocal, and then z·(1/σ) == z/σ for every z, normal, subnormal or huge (division is
    the oracle); other σ (3, 1.7, 2's neighbour, 2^-1074 whose reciprocal overflows) divide."""
    rng = np.random.default_rng(5)
    z = np.concatenate([rng.standard_normal(2000) * 10.0 ** rng.uniform(-310, 308, 2000), [0.0, -0.0, 5e-324, 1e308]])
    for width in (2.0, 0.5, 1.0, 2.0 ** -1022, 2.0 ** 1022, 2.0 ** 1023, 2.0 ** -1074, 3.0, 1.7, np.nextafter(2.0, 3.0)):
        scale, multiply = kernels.reciprocal_if_exact(width)
        assert multiply == (width in (2.0, 0.5, 1.0, 2.0 ** -1022, 2.0 ** 1022, 2.0 ** 1023)), width
        if multiply:
            with np.errstate(over="ignore"):  # both sides overflow alike for the largest z
                assert np.array_equal(z * scale, z / width), width
        else:
            assert scale == width


def test_evaluate_compiled_validates_as_evaluate_does():
    from it2exp.compiled import evaluate_compiled

    approximator = approximators()[0]
    theta = np.zeros((6, approximator.n_params))
    with pytest.raises(ValueError, match="x must be finite"):
        evaluate_compiled(approximator, np.array([np.nan, 0, 0, 0]), theta)
    with pytest.raises(ValueError, match="theta must have shape"):
        evaluate_compiled(approximator, np.zeros(4), theta[:, :-1])
    with pytest.raises(NotImplementedError, match="approximator"):
        evaluate_compiled(object(), np.zeros(4), theta)
