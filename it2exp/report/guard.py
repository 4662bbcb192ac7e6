"""CI guard on the committed reproduction: fresh replicas of the 12 cells against reports/replicas.csv.

`it2exp-report guard FRESH_DIR [--committed reports/replicas.csv] [--claims reports/claims.json]`
checks the fresh replicas below FRESH_DIR (`make reproduce-check` writes them) cell by cell, and
the fresh claim verdicts against the committed ones: exit 0 if all hold, 1 if not. The bands (a
stable cell's STABLE_FACTOR x spread, an erratic cell's p5-p95 and Clopper-Pearson interval) and
why they hold across machines: docs/report.md, "The reproduction guard".
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Tuple

from scipy.stats import binomtest

from . import Page, ReportError, arg, claims as claims_mod, paper_values
from .frame import load
from .replicas import ERRATIC, STATS, classify_all, supported_digits

METRICS = paper_values.COLUMNS
STABLE_FACTOR = 2.0
DIVERGED_CONFIDENCE = 0.99
MIN_OK_FOR_BAND = 16  # ok replicas on each side for an erratic cell's medians to be guarded

Key = Tuple[str, str, str]


def load_committed(path) -> Dict[Key, dict]:
    """{(case, approximator, controller): {class, runs, diverged, metrics: {metric: {stat: value}}}}."""
    with open(Path(path), newline="", encoding="utf-8") as fh:
        return {(r["case"], r["approximator"], r["controller"]): {
            "class": r["class"], "runs": int(r["runs"]), "diverged": int(r["diverged"]),
            "metrics": {m: {s: float(r[f"{m}_{s}"] or "nan") for s in STATS + ("spread",)} for m in METRICS}}
            for r in csv.DictReader(fh)}


def stable_tolerance(spread: float) -> float:
    """Relative tolerance of a stable cell's median: STABLE_FACTOR x spread + a unit of the last
    significant digit replicas.csv prints for that spread (it was rounded to it)."""
    return STABLE_FACTOR * spread + 10.0 ** (1 - supported_digits(spread))


def violations(fresh: Mapping[Key, object], committed: Mapping[Key, dict]) -> list[str]:
    """Every cell/metric where the fresh replicas (`replicas.Replicas` by key) leave the committed
    cell's band; the empty list when the guard passes."""
    out = []
    for key in sorted(set(committed) | set(fresh)):
        name = "/".join(key)
        if key not in fresh or key not in committed:
            out.append(f"{name}: present in only one of fresh and committed")
            continue
        ref, new = committed[key], fresh[key]
        erratic = ref["class"] == ERRATIC
        if erratic:
            ci = binomtest(ref["diverged"], ref["runs"]).proportion_ci(DIVERGED_CONFIDENCE, method="exact")
            lo, hi = float(ci.low), float(ci.high)  # exact (Clopper-Pearson)
            if not lo <= new.diverged / new.runs <= hi:
                out.append(f"{name}: {new.diverged}/{new.runs} replicas diverged, outside the "
                           f"{DIVERGED_CONFIDENCE:g} interval [{lo:.3g}, {hi:.3g}] of the committed "
                           f"{ref['diverged']}/{ref['runs']}")
        elif new.diverged:
            out.append(f"{name}: {new.diverged}/{new.runs} replicas diverged; the committed stable cell had none")
        # too few ok replicas on either side to estimate an erratic cell's band or median
        few = min(ref["runs"] - ref["diverged"], new.runs - new.diverged) < MIN_OK_FOR_BAND
        for metric in METRICS:
            c, ours = ref["metrics"][metric], new.metrics[metric]["median"]
            if math.isnan(c["median"]) or math.isnan(ours):
                if math.isnan(c["median"]) != math.isnan(ours):
                    out.append(f"{name} {metric}: fresh median {ours}, committed {c['median']} "
                               "(no ok replica in one of them)")
            elif erratic and not few and not c["p5"] <= ours <= c["p95"]:
                out.append(f"{name} {metric}: fresh median {ours:.6g} outside the committed "
                           f"p5-p95 [{c['p5']:.6g}, {c['p95']:.6g}] (erratic)")
            elif not erratic and abs(ours - c["median"]) > (tol := stable_tolerance(c["spread"])) * abs(c["median"]):
                out.append(f"{name} {metric}: fresh median {ours:.10g}, committed {c['median']:.10g} "
                           f"(stable, relative tolerance {tol:.2g})")
    return out


def claim_changes(fresh: List[dict], committed: List[dict]) -> list[str]:
    """Every claim whose fresh verdict differs from the committed one."""
    old = {c["id"]: c["verdict"] for c in committed}
    new = {c["id"]: c["verdict"] for c in fresh}
    return [f"claim {k}: fresh verdict {new.get(k, 'missing')!r}, committed {old.get(k, 'missing')!r}"
            for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]


def _read_option(option: str, path, read):
    """`read(path)`, or one line naming the option and the path (missing, or not the report's file)."""
    try:
        return read(path)
    except (OSError, KeyError, ValueError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else f"{type(exc).__name__}: {exc}"
        raise ReportError(f"{option} {path}: {why}") from None


def check(paths, committed_csv, claims_json: Optional[str]) -> tuple[list[str], int]:
    """(violations, cells checked) of the fresh replicas below `paths` against the committed
    replicas.csv and, unless `claims_json` is empty, the committed claim verdicts."""
    committed = _read_option("--committed", committed_csv, load_committed)
    committed_claims = _read_option("--claims", claims_json,
                                    lambda p: json.loads(Path(p).read_text(encoding="utf-8")) if p else None)
    frame = load(paths)
    reps = classify_all(frame)
    found = violations(reps, committed)
    if committed_claims is not None:
        found += claim_changes(claims_mod.evaluate(frame), committed_claims)
    return found, len(reps)


PAGE = Page("guard", 40, "fresh replicas against the committed ones", (
    arg("paths", nargs="+", metavar="FRESH_DIR", help="directories (or traces.h5) of fresh replicas"),
    arg("--committed", default="reports/replicas.csv", help="default: reports/replicas.csv"),
    arg("--claims", default="reports/claims.json",
        help="committed claim verdicts to compare (default: reports/claims.json; '' to skip)")))


def main(args):
    found, n_cells = check(args.paths, args.committed, args.claims)
    for line in found:
        print(line)
    return (f"{n_cells} cells against {args.committed}: "
            + (f"{len(found)} violations" if found else "all within their committed bands")), 1 if found else 0
