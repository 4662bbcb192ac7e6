"""Errata 11 (`errata.firing`): does the log-domain firing give the erratic cell one distribution
across both loops, and does it leave the stable cells alone?

1. Case-1 it2 + baseline, `perturbation=replicas` (x(0) moved by 1e-12 N(0, I) per seed): the
   share of diverged replicas in the engine (it2exp.compiled.simulate) and in the independent
   numpy loop (tests/reference_loop.py, built from it2exp.fuzzy), on the same inputs, with
   errata.firing=linear and =log_sum_exp, with Clopper–Pearson 95 % intervals (scipy).
   Over the replicas that ran, each loop's IAE and IAU (median [p5, p95]) and whether the two
   loops' replicas are one distribution (two-sample Kolmogorov–Smirnov, scipy).
2. The engine's exact reducer against the numpy one far outside the rule base (ERRATA 11's
   known limit).
3. The stable cells (case 1–3, it2 + iait2f and type1 + iait2f) in both loops: the largest
   relative difference of IAE, IAU and of every trace between the two settings.

  .venv/bin/python benchmarks/firing_divergence.py [--replicas 32] [--oracle-replicas 32] [--seeds 3]

Prints the markdown tables that reports/ERRATA.md item 11 quotes.
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import binomtest, ks_2samp

from it2exp.compiled import evaluate, simulate
from it2exp.compose import compose
from it2exp.experiment import batch_inputs, design
from it2exp.fuzzy import IT2Approximator, RuleBase
from it2exp.metrics import tracking_metrics

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference_loop import simulate as reference_simulate  # noqa: E402

FIRINGS = ("linear", "log_sum_exp")
ERRATIC = ["experiment=case1", "controller=baseline", "approximator=it2", "perturbation=replicas"]
STABLE = [[f"experiment=case{case}", "controller=iait2f", f"approximator={kind}"]
          for case in (1, 2, 3) for kind in ("it2", "type1")]


def inputs(overrides, firing, seeds):
    cfg = compose(list(overrides) + [f"errata.firing={firing}"])
    return batch_inputs(cfg, design(cfg), list(seeds))


def share_row(loop, firing, diverged):
    k, n = int(np.sum(diverged)), len(diverged)
    interval = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    return f"| {loop} | `{firing}` | {k} / {n} | {k / n:.2f} | [{interval.low:.2f}, {interval.high:.2f}] |"


LOOPS = (("engine", simulate), ("numpy oracle", reference_simulate))
METRICS = ("IAE", "IAU")


def band(values):
    """median [p5, p95] of one metric channel over the replicas."""
    p5, median, p95 = np.percentile(values, [5, 50, 95])
    return f"{median:.4g} [{p5:.4g}, {p95:.4g}]"


def divergence_shares(replicas, oracle_replicas):
    """Three tables: the divergence shares; each loop's IAE, IAU over its replicas that did
    not diverge; and whether the two loops' replicas (and the oracle's two settings) are one
    distribution (two-sample Kolmogorov–Smirnov p-values) and how far apart they are
    replica by replica."""
    shares = ["| loop | errata.firing | diverged | share | Clopper–Pearson 95 % |", "|---|---|---|---|---|"]
    spread = ["| loop | errata.firing | replicas run | IAE₁ | IAE₂ | IAU₁ | IAU₂ |", "|---|---|---|---|---|---|---|"]
    results = {}
    for (name, run), count in zip(LOOPS, (replicas, oracle_replicas)):
        for firing in FIRINGS:
            start = time.perf_counter()
            result = run(*inputs(ERRATIC, firing, range(count)))
            metrics = tracking_metrics(result.t, result.y, result.y_ref, result.u)
            results[name, firing] = metrics, result.diverged
            shares.append(share_row(name, firing, result.diverged))
            ran = ~result.diverged
            columns = [band(metrics[key][ran, channel]) if ran.any() else "" for key in METRICS for channel in (0, 1)]
            spread.append(f"| {name} | `{firing}` | {int(ran.sum())} of {count} | " + " | ".join(columns) + " |")
            print(f"  {name} {firing}: {time.perf_counter() - start:.0f} s", file=sys.stderr)
    common = min(replicas, oracle_replicas)
    same = ["| replicas of | against | KS p-value: IAE₁, IAE₂, IAU₁, IAU₂ | replicas run in both "
            "| replica by replica, max relative difference of IAE / IAU |", "|---|---|---|---|---|"]
    for a, b in ((("engine", "linear"), ("numpy oracle", "linear")),
                 (("engine", "log_sum_exp"), ("numpy oracle", "log_sum_exp")),
                 (("numpy oracle", "linear"), ("numpy oracle", "log_sum_exp"))):
        (first, first_diverged), (second, second_diverged) = results[a], results[b]
        ran_a, ran_b = ~first_diverged, ~second_diverged  # each one's own replicas that ran
        p_values = ", ".join(f"{ks_2samp(first[key][ran_a, c], second[key][ran_b, c]).pvalue:.2g}"
                             for key in METRICS for c in (0, 1)) if min(ran_a.sum(), ran_b.sum()) >= 8 else "(too few ran)"
        ran = ~(first_diverged[:common] | second_diverged[:common])
        pairs = {key: (first[key][:common][ran], second[key][:common][ran]) for key in METRICS}
        differences = " / ".join(f"{relative_difference(*pairs[key]):.1e}" for key in METRICS) if ran.any() else ""
        same.append(f"| {a[0]} `{a[1]}` | {b[0]} `{b[1]}` | {p_values} | {int(ran.sum())} of {common} | {differences} |")
    return shares, spread, same


def relative_difference(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.abs(a).max()
    return float(np.abs(a - b).max() / scale) if scale else float(np.abs(a - b).max())


def stable_differences(seeds):
    rows = ["| loop | cell | diverged (linear / log_sum_exp) | IAE | IAU | largest trace |", "|---|---|---|---|---|---|"]
    for (name, run), overrides in itertools.product(LOOPS, STABLE):
        linear, log_sum_exp = (run(*inputs(overrides, firing, range(seeds))) for firing in FIRINGS)
        metrics = [tracking_metrics(r.t, r.y, r.y_ref, r.u) for r in (linear, log_sum_exp)]
        traces = max(relative_difference(getattr(linear, f.name), getattr(log_sum_exp, f.name))
                     for f in dataclasses.fields(linear) if f.name not in ("diverged", "diverged_time"))
        cell = " ".join(o.split("=")[1] for o in overrides)
        rows.append(f"| {name} | {cell} | {int(linear.diverged.sum())} / {int(log_sum_exp.diverged.sum())} of {seeds} "
                    f"| {relative_difference(metrics[0]['IAE'], metrics[1]['IAE']):.1e} "
                    f"| {relative_difference(metrics[0]['IAU'], metrics[1]['IAU']):.1e} | {traces:.1e} |")
    return rows


def exact_reducer_disagreement(distances=(30, 36, 37, 38, 39, 40, 45, 60), count=300):
    """The engine's exact reducer (loop.exact_basis, an iteration) against the numpy one
    (typereduce, every switch point) with the paper's rule base, at states near `distance`
    on every input (± 0.5, random θ): the share of states whose y differ by more than 1e-3."""
    rng = np.random.default_rng(1)
    rows = ["| errata.firing | " + " | ".join(f"{d}" for d in distances) + " |", "|---" * (len(distances) + 1) + "|"]
    for firing in FIRINGS:
        approximator = IT2Approximator(RuleBase.from_layout(4, np.arange(-3.0, 4.0), "diagonal", sigma=2.0, delta=0.5,
                                                            normalisation=firing))
        shares = []
        for distance in distances:
            x = distance + rng.uniform(-0.5, 0.5, (count, 4))
            theta = rng.normal(size=(count, 2, approximator.n_params))
            gap = np.abs(evaluate(approximator, x, theta)[0] - approximator.evaluate(x, theta)[0]).max(axis=1)
            shares.append(f"{np.mean(gap > 1e-3):.2f}")
        rows.append(f"| `{firing}` | " + " | ".join(shares) + " |")
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replicas", type=int, default=32, help="engine replicas of the erratic cell")
    parser.add_argument("--oracle-replicas", type=int, default=32, help="numpy-oracle replicas of the erratic cell")
    parser.add_argument("--seeds", type=int, default=3, help="seeds of each stable cell")
    args = parser.parse_args(argv)
    print("Case-1 it2 + baseline, perturbation=replicas:\n")
    shares, spread, same = divergence_shares(args.replicas, args.oracle_replicas)
    print("\n".join(shares))
    print("\nIAE and IAU (median [p5, p95]) over the replicas that ran:\n")
    print("\n".join(spread))
    print("\nOne distribution? (two-sample Kolmogorov–Smirnov over the replicas that ran):\n")
    print("\n".join(same))
    print("\nThe engine's exact reducer against the numpy one: share of states whose y differ by > 1e-3, "
          "at x = (column) ± 0.5 on every input (the centres are −3 … 3):\n")
    print("\n".join(exact_reducer_disagreement()))
    print("\nStable cells, errata.firing=linear against log_sum_exp (max relative difference):\n")
    print("\n".join(stable_differences(args.seeds)))


if __name__ == "__main__":
    main()
