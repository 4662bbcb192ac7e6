"""Benchmark of it2exp.fuzzy: batched type reduction vs pyit2fls per case, and the approximators.

1. The same random M = 7 interval weighted averages (batches of 1,000 and 10,000) reduced
   by our batched km, ekm, eiasc, exhaustive and basis (numpy), and by
   pyit2fls 0.9.0's KM and EIASC called once per case; results are checked to agree (to
   1e-12) and the per-evaluation medians and ratios are printed.  Goal: >= 100x faster
   per evaluation.
2. Firing + type reduction of K = 6 outputs for 1,000 states (n = 4 inputs, M = 7
   diagonal rules): IT2Approximator.evaluate and Type1Approximator.evaluate (numpy), and
   the same by the engine's loop (it2exp.compiled.evaluate, checked to 1e-12 first).  Goal <= 5 ms.

Run standalone: .venv/bin/python benchmarks/bench_fuzzy.py;  benchmarks/run_all.py calls main().
"""
from __future__ import annotations

import numpy as np

from it2exp.fuzzy import IT2Approximator, RuleBase, Type1Approximator, basis, eiasc, ekm, exhaustive, km
from timing import load_line, median_seconds

M, K, N_INPUTS, N_STATES = 7, 6, 4, 1000
BATCHES = (1_000, 10_000)
OURS_REPEATS, PEER_REPEATS, APPROXIMATOR_REPEATS = 15, 3, 31
SPEEDUP_GOAL, APPROXIMATOR_GOAL_MS, AGREE_TOL = 100.0, 5.0, 1e-12


def _random_cases(n, seed=0):
    rng = np.random.default_rng(seed)
    f_upper = rng.uniform(0.0, 1.0, (n, M))
    f_lower = f_upper * rng.uniform(0.0, 1.0, (n, M))
    y_left = rng.normal(0.0, 1.0, (n, M))
    return f_lower, f_upper, y_left, y_left + rng.uniform(0.0, 1.0, (n, M))


def _pyit2fls():
    try:
        import pyit2fls
    except ImportError:
        return None
    return pyit2fls


def _per_case(algorithm, f_lower, f_upper, y_left, y_right):
    intervals = np.stack([y_left, y_right, f_lower, f_upper], axis=-1)  # pyit2fls: (M, 4) per case
    return np.array([algorithm(case) for case in intervals], dtype=float)


def _bench_reducers(n, peer):
    cases = _random_cases(n)
    ours = {"km": km, "ekm": ekm, "eiasc": eiasc, "exhaustive": exhaustive, "basis": lambda *c: basis(*c)[:2]}
    result = {"batch": n, "ours_us": {}, "peer_us": {}, "max_diff": {}}
    reference = exhaustive(*cases)
    for name, function in ours.items():
        got = function(*cases)
        result["max_diff"][name] = max(float(np.abs(g - r).max()) for g, r in zip(got, reference))
        result["ours_us"][name] = 1e6 * median_seconds(lambda: function(*cases), OURS_REPEATS) / n
    if peer is not None:
        for name, algorithm in (("KM", peer.KM_algorithm), ("EIASC", peer.EIASC_algorithm)):
            got = _per_case(algorithm, *cases)
            result["max_diff"]["pyit2fls " + name] = float(np.abs(got - np.stack(reference, axis=-1)).max())
            seconds = median_seconds(lambda: _per_case(algorithm, *cases), PEER_REPEATS)
            result["peer_us"][name] = 1e6 * seconds / n
    return result


def _print_reducers(result):
    n = result["batch"]
    print(f"\nType reduction, M = {M}, batch {n:,} (median per evaluation; ours {OURS_REPEATS} repeats, "
          f"pyit2fls {PEER_REPEATS} repeats)")
    for name, us in result["ours_us"].items():
        print(f"  ours {name:<15s} {us:9.3f} us   max |diff| vs exhaustive {result['max_diff'][name]:.1e}")
    for name, us in result["peer_us"].items():
        print(f"  pyit2fls {name:<11s} {us:9.3f} us   max |diff| vs exhaustive {result['max_diff']['pyit2fls ' + name]:.1e}")
    for ours_name, peer_name in (("km", "KM"), ("eiasc", "EIASC"), ("basis", "KM")):
        if peer_name in result["peer_us"] and ours_name in result["ours_us"]:
            ratio = result["ours_us"][ours_name] / result["peer_us"][peer_name]
            met = "met" if 1 / ratio >= SPEEDUP_GOAL else "NOT met"
            print(f"  ours {ours_name} / pyit2fls {peer_name}: time ratio {ratio:.4f} = {1 / ratio:,.0f}x faster "
                  f"(goal >= {SPEEDUP_GOAL:.0f}x: {met})")
    agree = all(d <= AGREE_TOL for d in result["max_diff"].values())
    print(f"  all results agree to {AGREE_TOL:g}: {agree}")
    result["agree"] = agree


def _compiled(name):
    """it2exp.compiled.<name>, or None without numba."""
    try:
        import it2exp.compiled as compiled
    except ImportError:
        return None
    return getattr(compiled, name)


def _bench_approximators():
    rules = RuleBase.from_layout(N_INPUTS, np.linspace(-3.0, 3.0, M), "diagonal", sigma=2.0, delta=0.5)
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 2.0, (N_STATES, N_INPUTS))
    compiled = _compiled("evaluate")
    result = {}
    for name, approximator in (("IT2Approximator", IT2Approximator(rules)), ("Type1Approximator", Type1Approximator(rules))):
        theta = rng.normal(size=(N_STATES, K, approximator.n_params))
        want = approximator.evaluate(x, theta)  # also the warm-up
        result[name] = 1e3 * median_seconds(lambda: approximator.evaluate(x, theta), APPROXIMATOR_REPEATS)
        if compiled is not None:
            got = compiled(approximator, x, theta)  # warm-up: numba compile or cache load
            if not all(np.allclose(g, w, rtol=0, atol=AGREE_TOL) for g, w in zip(got, want)):
                raise AssertionError(f"it2exp.compiled.evaluate differs from {name}.evaluate")
            result[name + " compiled"] = 1e3 * median_seconds(lambda: compiled(approximator, x, theta),
                                                               APPROXIMATOR_REPEATS)
    print(f"\nApproximator.evaluate: {N_STATES:,} states, n = {N_INPUTS}, M = {M} diagonal rules, K = {K} outputs "
          f"(median of {APPROXIMATOR_REPEATS} repeats; compiled = it2exp.compiled.evaluate, checked "
          f"to {AGREE_TOL:g} against evaluate)")
    for name, ms in result.items():
        met = "met" if ms <= APPROXIMATOR_GOAL_MS else "NOT met"
        print(f"  {name:<27s} {ms:7.3f} ms per call   (goal <= {APPROXIMATOR_GOAL_MS:g} ms: {met})")
    return result


def main():
    """Run both benchmarks, print the figures and return them as a dict."""
    print(load_line())
    peer = _pyit2fls()
    if peer is None:
        print("pyit2fls is not installed: timing our reducers only")
    reducers = []
    for n in BATCHES:
        reducers.append(_bench_reducers(n, peer))
        _print_reducers(reducers[-1])
    return {"reducers": reducers, "approximators_ms": _bench_approximators()}


if __name__ == "__main__":
    main()
