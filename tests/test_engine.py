"""The engine (it2exp.compiled: the loop written once in loop.py) against independent oracles.

Oracles:
- the building blocks, function by function on random inputs: the approximators'
  `evaluate` (it2exp.fuzzy), the plants' drift and input_gain (it2exp.plants), the
  backlash step (it2exp.hysteresis), the history buffer (it2exp.delay), np.linalg.solve,
  and the projection's defining properties;
- an independent plain loop, tests/reference_loop.py (vectorised numpy, built from the
  building blocks), on the same plant, controller, scenario and initial state.

Tolerances. The engine sums in its own order (no numpy rounding is imitated), so the two
loops differ from the first step in the last bits. Over a short horizon (1 s; two steps
for the pendulum's and the belt's fuzzy loops, where the reference loop itself departs
from a run with x0 moved by one ulp by 1e-10 within 0.03 s) every dataset of Result must
agree to RTOL = 1e-9 relative to its largest magnitude, with the same NaN pattern and
divergence flags (measured: ≤ 2e-15). Over the full 20 s the loops near divergence (the
baseline cells, errata 9) amplify those bits to O(1) — they are the "erratic" cells of
reports/REPRODUCTION.md — so the full-horizon comparison is made on the stable cells, to
FULL_RTOL on IAE/IAU.

Bit-equality is asserted only where the path is the same: a run in a batch against the
same run alone, on this machine.
"""
import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from it2exp.compiled import UnsupportedError, evaluate, loop, simulate
from it2exp.compose import compose
from it2exp.delay import HistoryBuffer, NoDelay
from it2exp.experiment import draw_scenario, batch_results, design
from it2exp.fuzzy import IT2Approximator, RuleBase, Type1Approximator
from it2exp.hysteresis import step_unchecked
from it2exp.plants import PLANTS
from it2exp.sim import Result
from reference_loop import simulate as reference_simulate

RTOL = 1e-9
# Full 20 s, the stable cells: IAE/IAU of engine and reference loop (measured: ≤ 3e-7 on
# it2+iait2f, where a 1e-12 move of x(0) moves them by up to 1.4e-5; ≤ 1e-11 on type1+iait2f).
FULL_RTOL = 1e-4


def prepared(overrides, seeds=(0,), horizon=1.0):
    """(plant, controller, scenario, settings, x0, x_hat0, Theta0) as run_batch builds them."""
    cfg = compose([f"sim.horizon={horizon}"] + list(overrides))
    d = design(cfg)
    scenario, x0, x_hat0, plant = draw_scenario(cfg, d, list(seeds))
    Theta0 = np.broadcast_to(d.Theta0, (len(seeds),) + d.Theta0.shape).copy()
    return plant, d.controller, scenario, d.settings, x0, x_hat0, Theta0


def both(overrides, seeds=(0,), horizon=1.0):
    args = prepared(overrides, seeds, horizon)
    return reference_simulate(*args), simulate(*args)


def relative_differences(reference, engine):
    """{dataset: max |Δ| / max |reference|}, after checking shapes, NaN patterns and flags."""
    out = {}
    for field in dataclasses.fields(Result):
        if getattr(reference, field.name) is None:  # the reference integrates IAE/IAU only when it records every step
            continue
        a, b = np.asarray(getattr(reference, field.name)), np.asarray(getattr(engine, field.name))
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


def assert_close(reference, engine, rtol=RTOL):
    differences = relative_differences(reference, engine)
    worst = max(differences, key=differences.get)
    assert differences[worst] <= rtol, f"{worst}: relative difference {differences[worst]:.3g} > {rtol}"


# ----------------------------------------------------------------------------- the whole loop
@pytest.mark.parametrize("controller", ["iait2f", "baseline"])
@pytest.mark.parametrize("approximator", ["it2", "type1"])
@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_paper_cases_match_the_reference_loop(case, approximator, controller):
    reference, engine = both([f"experiment={case}", f"approximator={approximator}", f"controller={controller}"])
    assert not reference.diverged.any()
    assert_close(reference, engine)


@pytest.mark.slow
@pytest.mark.parametrize("approximator", ["it2", "type1"])
@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_stable_cells_match_the_reference_loop_over_the_whole_horizon(case, approximator):
    overrides = [f"experiment={case}", f"approximator={approximator}", "controller=iait2f"]
    args = prepared(overrides, horizon=20.0)
    reference, engine = (batch_results([0], run(*args))[0] for run in (reference_simulate, simulate))
    assert reference["status"] == engine["status"] == "ok"
    for name in ("IAE", "IAU"):
        np.testing.assert_allclose(engine["metrics"][name], reference["metrics"][name], rtol=FULL_RTOL)


def projection_radii():
    """D₁, D₂ at 0.9 of the initial norms, so the projection (46)-(47) acts."""
    Theta0 = design(compose(["experiment=case3"])).Theta0
    return [f"controller.D1={0.9 * np.linalg.norm(Theta0[:2])}", f"controller.D2={0.9 * np.linalg.norm(Theta0[2:])}"]


@pytest.mark.parametrize("variant", [
    ["sim.method=zoh"],
    ["approximator.reducer=nie_tan"],
    ["approximator.reducer=eiasc"],
    ["approximator.half=false"],
    ["controller.regularization=none"],
    ["controller.nominal=exact", "sim.horizon=0.3"],  # diverges at 0.75 s (reference) or 0.8 s (engine)
    ["errata.adapt_sign=printed"],
    ["errata.drift_sign=eq65"],
    ["delay=constant"],
    ["delay.negative=clip"],
    ["hysteresis=fig1", "sim.horizon=0.4"],  # separates by 1e-9 at 0.55 s, diverges soon after
    ["sim.record_every=5"],
    ["approximator.sigma=1.7"],
    ["approximator=type1", "approximator.delta=0.5"],  # the type-1 firing ignores δ
    "projection",
], ids=lambda v: v if isinstance(v, str) else "-".join(v))
def test_case3_variants_match_the_reference_loop(variant):
    """Each over 1 s, except two erratic variants that diverge within a second, at a time the
    last bits decide: the exact nominal model under the fuzzy systems' adaptation, and the
    backlash of Fig. 1; they are compared over the time before the two loops separate."""
    overrides = projection_radii() if variant == "projection" else variant
    reference, engine = both(["experiment=case3"] + overrides)
    assert_close(reference, engine)


@pytest.mark.parametrize("disturbance", ["sinusoids", "bandlimited"])
def test_disturbance_noise_and_per_run_plants_match_the_reference_loop(disturbance):
    overrides = ["experiment=case3", f"disturbance={disturbance}", "disturbance.amplitude=0.5",
                 "disturbance.noise_std=0.001", "plant.x0_noise_std=0.05", "+plant.uncertainty.me=0.1",
                 "+plant.uncertainty.lce=0.1"]
    reference, engine = both(overrides, seeds=(0, 1, 2))
    assert not np.array_equal(reference.y[0], reference.y[1])  # the runs do differ
    assert_close(reference, engine)


def test_runs_diverging_at_different_steps_diverge_at_the_same_steps():
    """errata.kc=printed with the exact model: A − BK_Cᵀ is unstable, each run leaves the
    bound (20, reached while the two loops still agree) at its own step, and is frozen
    there (NaN afterwards) while the others go on."""
    reference, engine = both(["errata.kc=printed", "controller.nominal=exact", "plant.x0_noise_std=0.05",
                              "sim.divergence_bound=20"], seeds=tuple(range(12)))
    assert reference.diverged.all() and len(set(reference.diverged_time)) > 1
    assert np.array_equal(reference.diverged_time, engine.diverged_time)
    assert_close(reference, engine)  # includes the NaN pattern after each divergence


PER_RUN = ["experiment=case3", "disturbance=sinusoids", "disturbance.amplitude=0.5", "disturbance.noise_std=0.001",
           "plant.x0_noise_std=0.05", "+plant.uncertainty.me=0.1"]


def test_a_batch_gives_every_run_the_bits_it_gets_alone():
    """The same path on one machine: 70 runs (a full block of 64 lanes, then 6) against
    each run alone (one lane): bit for bit, whichever lane and block a run gets."""
    from it2exp.compiled.engine import BLOCK

    seeds = tuple(range(BLOCK + 6))
    batch = simulate(*prepared(PER_RUN, seeds, horizon=0.5))
    for i in (0, 1, BLOCK - 1, BLOCK, BLOCK + 5):
        single = simulate(*prepared(PER_RUN, (seeds[i],), horizon=0.5))
        for field in dataclasses.fields(Result):
            value = getattr(batch, field.name)
            per_run = value if field.name in ("t", "y_ref") else value[i:i + 1]
            assert np.array_equal(per_run, getattr(single, field.name), equal_nan=True), (i, field.name)


# ----------------------------------------------------------------------------- unsupported parts
@dataclasses.dataclass(frozen=True)
class CustomDelay(NoDelay):
    pass


def test_parts_the_loop_does_not_implement_are_refused_naming_them():
    plant, controller, scenario, settings, x0, x_hat0, Theta0 = prepared(["experiment=case2"])
    rest = (settings, x0, x_hat0, Theta0)
    with pytest.raises(UnsupportedError, match="CustomDelay"):
        simulate(plant, controller, dataclasses.replace(scenario, delay=CustomDelay()), *rest)
    with pytest.raises(UnsupportedError, match="approximator"):
        simulate(plant, dataclasses.replace(controller, approximator=object()), scenario, *rest)


def test_arrays_that_do_not_fit_the_plant_raise_value_error():
    """The loop indexes unchecked, so shapes are checked before it runs."""
    plant, controller, scenario, settings, x0, x_hat0, Theta0 = prepared(["experiment=case1"])
    with pytest.raises(ValueError, match="Theta0"):
        simulate(plant, controller, scenario, settings, x0, x_hat0, Theta0[:, :, :-1])
    with pytest.raises(ValueError, match="x_hat0"):
        simulate(plant, controller, scenario, settings, x0, x_hat0[:, :-1], Theta0)


# ----------------------------------------------------------------------------- piece by piece
def approximators():
    rules = RuleBase.from_layout(4, np.linspace(-3.0, 3.0, 7), "diagonal", sigma=2.0, delta=0.5)
    other = RuleBase.from_layout(4, np.linspace(-3.0, 3.0, 7), "diagonal", sigma=1.7, delta=0.5)
    grid = RuleBase.from_layout(2, np.linspace(-2.0, 2.0, 3), "grid", sigma=1.0, delta=0.3)
    return {"it2-exact": IT2Approximator(rules), "it2-nie-tan-w1": IT2Approximator(rules, reducer="nie_tan", half=False),
            "type1": Type1Approximator(rules), "it2-sigma-1.7": IT2Approximator(other),
            "it2-1-rule": IT2Approximator(RuleBase.from_layout(4, [0.5], "diagonal", sigma=2.0, delta=0.5)),
            "it2-grid-9-rules": IT2Approximator(grid), "type1-grid": Type1Approximator(grid)}


@pytest.mark.parametrize("name", list(approximators()))
def test_the_loops_fuzzy_systems_are_the_approximators_evaluate(name):
    """loop.approximate (firing, exact switch points by iteration, Nie–Tan, type-1) against
    it2exp.fuzzy's evaluate (exhaustive switch points after a sort), at random states,
    with tied consequents (the paper's initial values) and with every firing underflowing
    to 0 (the uniform basis). Agreement to 1e-12 of the values' scale."""
    approximator = approximators()[name]
    rng = np.random.default_rng(len(name))
    x = rng.normal(0.0, 2.0, (500, approximator.n_inputs))
    x[:5] = 60.0  # every rule's firing underflows to 0
    theta = rng.normal(size=(500, 6, approximator.n_params))
    theta[5:50] = np.round(theta[5:50])  # tied consequents
    (values, regressor), (want_values, want_regressor) = evaluate(approximator, x, theta), approximator.evaluate(x, theta)
    assert values.shape == want_values.shape and regressor.shape == want_regressor.shape
    np.testing.assert_allclose(values, want_values, rtol=0, atol=1e-12 * np.abs(want_values).max())
    # With tied consequents a rule whose y equals the optimum may take either firing: both
    # corners are optimal, so there the regressor need only reproduce the value (22)–(24).
    generic = np.ones(len(x), dtype=bool)
    generic[5:50] = False
    np.testing.assert_allclose(regressor[generic], want_regressor[generic], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.sum(theta * regressor, axis=-1), want_values, rtol=0,
                               atol=1e-12 * np.abs(want_values).max())
    grid, one = x[:6].reshape(2, 3, -1), theta[0]  # leading axes broadcast as in evaluate
    for got, want in zip(evaluate(approximator, grid, one), approximator.evaluate(grid, one)):
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())


def test_the_exact_switch_point_search_finds_the_enumerated_optimum():
    """exact_basis against brute force over all 2^M corners (an oracle that shares no step
    with it), from cold starts and from arbitrary warm starts (any start must converge)."""
    import itertools

    rng = np.random.default_rng(11)
    M, L = 6, 200
    lower = rng.uniform(0.0, 0.6, (M, L)) * (rng.uniform(size=(M, L)) > 0.2)
    upper = lower + rng.uniform(0.0, 0.6, (M, L))
    theta = rng.normal(size=(M, L))
    corners = np.array(list(itertools.product((0, 1), repeat=M)), dtype=bool)  # (2^M, M)
    f = np.where(corners[:, :, None], upper[None], lower[None])  # (2^M, M, L)
    with np.errstate(invalid="ignore"):
        averages = np.einsum("cml,ml->cl", f, theta) / f.sum(axis=1)
    for sign, want in ((1.0, np.nanmin(averages, axis=0)), (-1.0, -np.nanmax(averages, axis=0))):
        for start in (np.full(L, np.nan), rng.normal(0.0, 3.0, L)):
            switch, xi = start.copy(), np.empty((M, L))
            loop.exact_basis(theta, 0, sign, lower, upper, xi, 0, np.empty((M, L)), np.empty((5, L)), switch)
            np.testing.assert_allclose(switch, want, rtol=0, atol=1e-12)
            np.testing.assert_allclose(np.sum(xi * sign * theta, axis=0), want, rtol=0, atol=1e-12)  # (22)
            np.testing.assert_allclose(xi.sum(axis=0), 1.0, rtol=1e-12)


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_the_loops_plants_are_the_plants_drift_and_gain(name):
    """The compiled lanes of a plant's definition (records of its coefficients, views of
    each lane) give what its numpy evaluation gives; the definition itself is checked
    against independent oracles in tests/test_plants.py."""
    from it2exp.compiled.engine import coefficient_records
    from it2exp.compiled.kernel import _COPY, STANDALONE, _rebind

    plant = PLANTS[name]()
    lanes = _rebind(loop.plant_lanes, {"plant_definition": _COPY(type(plant).drift_and_gain)}, {}, "test")

    @STANDALONE  # the kernel's copies have no CPython wrapper: called from compiled code only, as in the loop
    def call(records, x, F, G):
        lanes(records, x, 0, F, G)

    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.5, (300, plant.n))
    F, G = np.empty((plant.m, len(x))), np.empty((plant.m, plant.m, len(x)))
    call(coefficient_records(plant, len(x)), np.ascontiguousarray(x.T), F, G)
    np.testing.assert_allclose(F.T, plant.drift(x), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(G.transpose(2, 0, 1), plant.input_gain(x), rtol=1e-13, atol=1e-13)


def test_the_loops_backlash_is_the_hysteresis_step():
    rng = np.random.default_rng(4)
    v0, w0, v1 = (rng.normal(0.0, 3.0, (2, 400)) for _ in range(3))
    v1[:, :10] = v0[:, :10]  # no change: ω stays exactly
    for alpha, c, b1 in ((0.3, 1.0, 1.0), (1.0, 3.1635, 0.345)):
        out = np.empty_like(v1)
        loop.backlash(alpha, c, b1, v0, w0, v1, out)
        np.testing.assert_allclose(out, step_unchecked(v0, w0, v1, alpha, c, b1), rtol=1e-13, atol=1e-13)
        assert np.array_equal(out[:, :10], w0[:, :10])


def test_the_loops_history_query_is_the_history_buffer():
    rng = np.random.default_rng(5)
    dt, N, n = 0.01, 3, 4
    x0 = rng.normal(size=(N, n))
    buffer = HistoryBuffer(x0, dt, 0.05)
    size = buffer.capacity
    hx, hv = np.empty((size, n, N)), np.empty((size, n, N))
    for k in range(12):  # more points than the ring holds: it wraps
        x, v = rng.normal(size=(N, n)), rng.normal(size=(N, n))
        buffer.push(k * dt, x, v)
        hx[k % size], hv[k % size] = x.T, v.T
    for t in (-0.01, 0.0, 0.0701, 0.08, 0.1049, 0.11, 0.1155, 0.12):  # before 0, inside, at and past the last point
        out = np.empty((n, N))
        loop.history_query(hx, hv, 12, dt, np.ascontiguousarray(x0.T), t, out)
        np.testing.assert_allclose(out.T, buffer.query(t), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("epsilon", [None, 1e-2])
def test_the_loops_gain_solve_is_linalg_solve_and_refuses_singular_matrices(epsilon):
    rng = np.random.default_rng(7)
    G = rng.standard_normal((2, 2, 2000)) * 10.0 ** rng.uniform(-3, 3, (1, 1, 2000))
    v = rng.standard_normal((2, 2000))
    G[:, :, 0], G[:, :, 1], G[0, 0, 2] = 0.0, [[1.0, 2.0], [2.0, 4.0 + 1e-16]], np.nan
    u = np.empty_like(v)
    loop.solve_gain(G, v, epsilon is not None, epsilon or 0.0, u, np.empty((2, 3)))
    matrix = G.transpose(2, 0, 1)
    rhs = v.T
    if epsilon is not None:
        rhs = np.einsum("lji,lj->li", matrix, rhs)
        matrix = np.einsum("lki,lkj->lij", matrix, matrix) + epsilon * np.eye(2)
    assert np.isnan(u[:, 2]).all()  # non-finite
    assert np.isnan(u[:, 0]).all() == (epsilon is None)  # G = 0: singular, unless regularised (then u = 0)
    regular = np.isfinite(matrix).all(axis=(1, 2)) & (np.abs(np.linalg.det(np.nan_to_num(matrix))) > 1e-300)
    regular[:3] = False
    want = np.linalg.solve(matrix[regular], rhs[regular][..., None])[..., 0]
    scale = np.abs(want).max(axis=1, keepdims=True) * np.linalg.cond(matrix[regular])[:, None]
    assert np.all(np.abs(u.T[regular] - want) <= 1e-13 * scale)


def test_the_loops_projection_removes_the_outward_part_only_on_the_sphere():
    """(46)–(47): on the sphere an outward update becomes tangent (⟨Θ, Θ̇⟩ = 0), an inward
    one and any update inside the ball are left alone; integrating the projected flow
    alone stays on the sphere to O(dt)."""
    rng = np.random.default_rng(8)
    Theta = rng.normal(size=(12, 5))
    D = np.linalg.norm(Theta, axis=0)  # every lane on its sphere (one radius per call: lane 0's)
    Theta = Theta / D * D[0]
    outward = Theta + rng.normal(scale=0.1, size=Theta.shape)
    scan = np.empty((5, 5))
    projected = outward.copy()
    loop.project(Theta, projected, 0, 12, D[0], scan)
    np.testing.assert_allclose(np.sum(Theta * projected, axis=0), 0, atol=1e-12)
    inward = -outward
    loop.project(Theta, inward, 0, 12, D[0], scan)
    np.testing.assert_allclose(inward, -outward)
    inside = outward.copy()
    loop.project(0.5 * Theta, inside, 0, 12, D[0], scan)
    np.testing.assert_allclose(inside, outward)
    X, dt = Theta.copy(), 1e-3
    for _ in range(100):
        rate = outward.copy()
        loop.project(X, rate, 0, 12, D[0], scan)
        X = X + dt * rate
    np.testing.assert_allclose(np.linalg.norm(X, axis=0), D[0], rtol=1e-3)


def test_evaluate_validates_as_the_approximators_evaluate_does():
    approximator = approximators()["it2-exact"]
    theta = np.zeros((6, approximator.n_params))
    with pytest.raises(ValueError, match="x must be finite"):
        evaluate(approximator, np.array([np.nan, 0, 0, 0]), theta)
    with pytest.raises(ValueError, match="theta must have shape"):
        evaluate(approximator, np.zeros(4), theta[:, :-1])
    with pytest.raises(UnsupportedError, match="approximator"):
        evaluate(object(), np.zeros(4), theta)


def test_the_loop_runs_as_plain_python_under_numba_disable_jit(tmp_path):
    """Guards the debugging path, not the loop's correctness: NUMBA_DISABLE_JIT=1 (documented
    in it2exp/compiled/__init__.py, for pdb and coverage) must run loop.py's functions as the
    Python they are written in, and give the compiled numbers. It compares loop.py with itself,
    so it is no oracle (that is tests/reference_loop.py, above); it fails when loop.py uses a
    construct that numba compiles but plain Python rejects or computes otherwise (numba-only
    intrinsics or typed containers, array semantics numba changes), which would leave the
    debugger nothing to step through. Three steps of case 3 (delay and backlash), to 1e-12:
    interpreted arithmetic is not the compiled path, so no bit-equality is asserted."""
    script = ("import sys, numpy as np\nfrom it2exp.compiled import simulate\nfrom it2exp.compose import compose\n"
              "from it2exp.experiment import batch_inputs, design\n"
              "cfg = compose(['experiment=case3', 'sim.horizon=0.03'])\n"
              "np.save(sys.argv[1], simulate(*batch_inputs(cfg, design(cfg), [0, 1])).y)\n")
    out = tmp_path / "plain.npy"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    subprocess.run([sys.executable, "-c", script, str(out)], env=env, check=True, timeout=300)
    compiled = simulate(*prepared(["experiment=case3"], seeds=(0, 1), horizon=0.03)).y
    np.testing.assert_allclose(np.load(out), compiled, rtol=1e-12, atol=1e-12)


def test_progress_comes_in_fractions_of_a_batch_and_chunks_change_no_bit(monkeypatch):
    """simulate reports its steps as it goes (several calls for one batch, adding up to the
    batch's runs, with a run that diverges midway counted whole), and integrating in chunks
    of 7 steps gives the bits of the default chunks (the same path: the state carried
    between calls is the state carried between steps)."""
    from it2exp.compiled import engine

    calls = []
    simulate(*prepared(["experiment=case3"], seeds=(0, 1, 2), horizon=10.0), progress=calls.append)
    assert len(calls) == 5 and sum(calls) == pytest.approx(3.0) and all(0 < c < 1 for c in calls)  # 1,001 steps
    calls.clear()
    diverging = simulate(*prepared(["errata.kc=printed", "controller.nominal=exact", "plant.x0_noise_std=0.05",
                                    "sim.divergence_bound=20"], seeds=(0, 1, 2), horizon=10.0), progress=calls.append)
    assert diverging.diverged.all() and sum(calls) == pytest.approx(3.0)  # the steps not taken counted at once
    monkeypatch.setattr(engine, "CHUNK", 7)
    chunked = simulate(*prepared(["experiment=case3", "plant.x0_noise_std=0.05"], seeds=(0, 1), horizon=0.5))
    monkeypatch.setattr(engine, "CHUNK", 250)
    whole = simulate(*prepared(["experiment=case3", "plant.x0_noise_std=0.05"], seeds=(0, 1), horizon=0.5))
    for field in dataclasses.fields(Result):
        assert np.array_equal(getattr(chunked, field.name), getattr(whole, field.name), equal_nan=True), field.name


KERNEL_ORDER_SCRIPT = """
import sys, numpy as np
from it2exp.compose import compose
from it2exp.experiment import run_batch
out = {}
for kind in sys.argv[2:]:
    out[kind] = run_batch(compose([f"controller={kind}", "sim.horizon=2"]), [0, 1])[0]["datasets"]["x"]
np.savez(sys.argv[1], **out)
"""


@pytest.mark.slow
def test_kernels_compiled_by_two_processes_run_as_alone_in_a_third(tmp_path):
    """Two kernels whose cached entries two processes compiled, loaded into one process in
    either order, give the runs each gives alone, bit for bit: their copies of the loop's
    kernel functions carry names of their own (kernel._copy), so a call of one kernel never
    resolves to the other's copy (the symptom, before: a heap corruption or other numbers)."""
    env = dict(os.environ, IT2EXP_KERNEL_DIR=str(tmp_path / "kernels"))
    alone = {}
    for kind in ("slotine_li", "pd"):
        subprocess.run([sys.executable, "-c", KERNEL_ORDER_SCRIPT, str(tmp_path / f"{kind}.npz"), kind], env=env,
                       check=True, timeout=900)
        alone[kind] = np.load(tmp_path / f"{kind}.npz")[kind]
    for order in (("slotine_li", "pd"), ("pd", "slotine_li")):
        both = tmp_path / f"{'-'.join(order)}.npz"
        subprocess.run([sys.executable, "-c", KERNEL_ORDER_SCRIPT, str(both), *order], env=env, check=True, timeout=900)
        for kind in order:
            assert np.array_equal(np.load(both)[kind], alone[kind]), (order, kind)
