"""The claims of Sections 5.1-5.4 as data (claims.yaml), each with the measure that tests it and a verdict.

A measure is a function of a source (`OursSource`: our runs; `PaperSource`: the paper's Table 1)
returning the verdict and the numbers that decided it; the thresholds (claims.yaml's `vocabulary`,
`V` here), verdicts and statistics are explained in docs/report-paper.md ("Claims").
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import partialmethod
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
import pandas as pd
import yaml

from . import paper_values
from .cells import PAIR, metric_column
from .frame import cell_runs, horizon, representative, table_values, traces_of
from .render import render

REGISTER = yaml.safe_load(Path(__file__).with_name("claims.yaml").read_text(encoding="utf-8"))
V: Dict[str, float] = REGISTER["vocabulary"]
T1, T2 = "type-1", "type-2"
REPRODUCED, PARTLY, NOT_REPRODUCED = "reproduced", "partly", "not reproduced"
NOT_TESTED, NA = "not tested", "n/a"
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, NOT_TESTED, NA)
# 4, not more: the stable cells' replicas agree to ~1e-5 relative (reports/replicas.csv), so a
# 5th or 6th digit of claims.json could differ on another machine; the verdicts use full precision
JSON_DIGITS = 4


class NotAvailable(Exception):
    """The source cannot provide a quantity the test needs (missing cell, or no trace)."""


class OursSource:
    """Our reproduction: robust statistics over each cell's replicas (a diverged replica = inf)."""
    is_paper = False

    def __init__(self, frame: pd.DataFrame):
        self.frame, self._used = frame, {}

    def begin(self) -> None:
        self._used = {}  # the statistics the measures read since `begin`, in order of first use

    def statistics(self) -> str:
        return "; ".join(self._used)

    def _use(self, what: str) -> None:
        self._used.setdefault(what)

    def _cell(self, case: int, side: str) -> pd.DataFrame:
        rows = cell_runs(self.frame, case, PAIR[side])
        if rows.empty:
            raise NotAvailable(f"no traces for case {case} {side}")
        return rows

    def _integral(self, kind, case, side):
        rows = self._cell(case, side)
        self._use(f"median over replicas of {kind} (a diverged replica = inf)")
        values = table_values(self.frame, rows, kind)
        diverged = np.full((int((rows["status"] != "ok").sum()), values.shape[1]), np.inf)
        return np.median(np.vstack([values, diverged]), axis=0)

    iae = partialmethod(_integral, "IAE")
    iau = partialmethod(_integral, "IAU")

    def diverged(self, case: int, side: str) -> int:
        self._use("share of replicas diverged")
        return int((self._cell(case, side)["status"] != "ok").sum())

    def effort(self, case: int, side: str, t0: float, t1: float) -> np.ndarray:
        """Median over runs of integral_{t0}^{t1} |u_i| dt (commanded u, trapezoid rule; inf if not finite)."""
        rows = self._cell(case, side)
        self._use(f"median over replicas of int_{t0:g}^{t1:g} |u| dt")
        vals = []
        for r in traces_of(rows, ("t", "y", "y_ref", "u")):
            mask = (r["t"] >= t0 - 1e-9) & (r["t"] <= t1 + 1e-9)
            u = np.abs(r["u"][mask])
            finite = mask.sum() >= 2 and np.isfinite(u).all()
            vals.append(np.trapezoid(u, r["t"][mask], axis=0) if finite else np.full(r["u"].shape[1], np.inf))
        return np.median(vals, axis=0)

    def late_error(self, case: int, side: str) -> np.ndarray:
        """Median over runs of max |e_i| over the last LATE_WINDOW s (half the horizon if shorter)."""
        rows = self._cell(case, side)
        self._use("median over replicas of the late max |e| (a diverged replica = inf)")
        window = min(V["LATE_WINDOW"], 0.5 * horizon(self.frame, rows))
        vals = []
        for ok, r in zip(rows["status"] == "ok", traces_of(rows, ("t", "y", "y_ref", "u"))):
            e = np.abs((r["y"] - r["y_ref"])[r["t"] >= r["t"][-1] - window - 1e-9])
            vals.append(e.max(axis=0) if ok and np.isfinite(e).all() else np.full(e.shape[1], np.inf))
        return np.median(vals, axis=0)

    def ref_amplitude(self, case: int, side: str) -> np.ndarray:
        self._use("max |y_ref| (the same reference in every replica)")
        rep = traces_of(representative(self._cell(case, side)), ("t", "y", "y_ref", "u"))[0]
        return np.nanmax(np.abs(rep["y_ref"]), axis=0)


class PaperSource:
    """The paper's own Table 1 as a source: IAE/IAU only, no traces; its finite entries read as
    "no diverged run"."""
    is_paper = True

    def begin(self) -> None:
        pass

    def statistics(self) -> str:
        return "the values printed in the paper's Table 1"

    def _integral(self, kind, case, side):
        if case not in paper_values.TABLE1:
            raise NotAvailable(f"the paper has no case {case}")
        return np.array([paper_values.value(case, side, metric_column(kind, i + 1)) for i in range(2)], float)

    iae = partialmethod(_integral, "IAE")
    iau = partialmethod(_integral, "IAU")

    def diverged(self, case, side):
        self.iae(case, side)
        return 0

    def _lacks(self, why, *a, **k):
        raise NotAvailable(why)

    effort = partialmethod(_lacks, "needs the control signal trace (Fig. 8), not in Table 1")
    late_error = partialmethod(_lacks, "needs the tracking error trace, not in Table 1")
    ref_amplitude = partialmethod(_lacks, "needs the reference trace")


def _div(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.divide(np.asarray(a, float), np.asarray(b, float))


def _graded(value: float, reproduced_at: float, partly_at: float, holds: bool = True) -> str:
    """`reproduced` when `holds` and value <= reproduced_at, `partly` when `holds` and value <=
    partly_at, else `not reproduced` (a NaN value is neither)."""
    return (REPRODUCED if value <= reproduced_at else PARTLY if value <= partly_at else NOT_REPRODUCED) \
        if holds else NOT_REPRODUCED


def _less(b: np.ndarray, a: np.ndarray) -> str:
    """`reproduced` when b < a in every channel, `partly` when only in the sum, else `not reproduced`."""
    return REPRODUCED if np.all(b < a) else PARTLY if np.sum(b) < np.sum(a) else NOT_REPRODUCED


def _count_verdict(n_ok: int, n: int) -> str:
    return REPRODUCED if n_ok == n else PARTLY if n_ok >= V["PARTLY_FRACTION"] * n else NOT_REPRODUCED


@dataclass
class Result:
    verdict: str
    numbers: Dict[str, object] = field(default_factory=dict)
    note: str = ""
    statistic: str = ""


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    statement: str
    test: str
    thresholds: Dict[str, float]
    measure: Callable[[object], Result]

    def evaluate(self, source) -> Result:
        source.begin()
        try:
            result = self.measure(source)
        except NotAvailable as exc:
            return Result(NA if source.is_paper else NOT_TESTED, {}, str(exc))
        result.statistic = source.statistics()
        return result


# --------------------------------------------------------------------------- measures
def _similar_case1(S) -> Result:
    a, b = S.iae(1, T1), S.iae(1, T2)
    r = _div(a, b)
    holds = bool(np.isfinite(r).all())
    dev = float(np.nanmax(np.maximum(r, _div(1.0, r)))) if holds else math.inf
    return Result(_graded(dev, V["SIMILAR"], V["SIMILAR_PARTLY"], holds), {
        "IAE type-1": a, "IAE type-2": b, "ratio type-1/type-2": r, "largest factor either way": dev})


def _effort_first_second(S) -> Result:
    e1, e2 = S.effort(1, T1, 0.0, V["FIRST_SECOND"]), S.effort(1, T2, 0.0, V["FIRST_SECOND"])
    return Result(_less(e2, e1), {"int_0^1 |u| type-1": e1, "int_0^1 |u| type-2": e2,
                                  "ratio type-2/type-1 (sum)": float(_div(np.sum(e2), np.sum(e1)))})


def _tracking_case1(S) -> Result:
    late, amp, nd = S.late_error(1, T2), S.ref_amplitude(1, T2), S.diverged(1, T2)
    rel = _div(late, amp)
    return Result(_graded(float(np.max(rel)), V["TRACK_TOL"], V["TRACK_PARTLY"], nd == 0), {
        "late max |e| type-2": late, "max |y_ref|": amp, "relative": rel, "diverged runs": nd})


def _retains(case: int):
    def measure(S) -> Result:
        sk, s1 = float(np.sum(S.iae(case, T2))), float(np.sum(S.iae(1, T2)))
        q, nd = float(_div(sk, s1)), S.diverged(case, T2)
        return Result(_graded(q, V["RETAIN"], V["RETAIN_PARTLY"], nd == 0), {
            f"sum IAE type-2 case {case}": sk, "sum IAE type-2 case 1": s1, "ratio": q, "diverged runs": nd})
    return measure


def _type1_errors(case: int):
    def measure(S) -> Result:
        t1k, t2k, t11 = S.iae(case, T1), S.iae(case, T2), S.iae(1, T1)
        a, b = float(np.max(_div(t1k, t2k))), float(np.max(_div(t1k, t11)))
        verdict = (NOT_REPRODUCED, PARTLY, REPRODUCED)[int(a >= V["NOTABLE"]) + int(b >= V["NOTABLE"])]
        return Result(verdict, {f"IAE type-1 case {case}": t1k, f"IAE type-2 case {case}": t2k,
                                "IAE type-1 case 1": t11, "max_i type-1/type-2": a,
                                f"max_i type-1 case {case}/case 1": b})
    return measure


def _less_effort(case: int):
    def measure(S) -> Result:
        u1, u2 = S.iau(case, T1), S.iau(case, T2)
        return Result(_less(u2, u1), {"IAU type-1": u1, "IAU type-2": u2,
                                      "ratio type-2/type-1 (sum)": float(_div(np.sum(u2), np.sum(u1)))})
    return measure


def _type2_robust_case3(S) -> Result:
    nd = S.diverged(3, T2)
    s3, s1 = float(np.sum(S.iae(3, T2))), float(np.sum(S.iae(1, T2)))
    q = float(_div(s3, s1))
    return Result(_graded(q, V["RETAIN"], math.inf, nd == 0), {
        "diverged runs type-2 case 3": nd, "sum IAE type-2 case 3": s3, "sum IAE type-2 case 1": s1, "ratio": q})


def _much_less_effort_case3(S) -> Result:
    u1, u2 = S.iau(3, T1), S.iau(3, T2)
    q = float(_div(np.sum(u2), np.sum(u1)))
    verdict = REPRODUCED if np.all(u2 < u1) and q <= V["MUCH_LESS"] else PARTLY if q < 1.0 else NOT_REPRODUCED
    return Result(verdict, {"IAU type-1": u1, "IAU type-2": u2, "ratio type-2/type-1 (sum)": q})


def _orderings(S) -> Result:
    failed, n = [], 0
    for case in paper_values.CASES:
        for kind, get in (("IAE", S.iae), ("IAU", S.iau)):
            a, b = get(case, T1), get(case, T2)
            n += len(a)
            failed += [f"case {case} {metric_column(kind, i + 1)}" for i in range(len(a)) if not b[i] < a[i]]
    return Result(_count_verdict(n - len(failed), n), {"type-2 < type-1": f"{n - len(failed)}/{n}",
                                                       "failed": ", ".join(failed) or "none"})


def _effort_every_case(S) -> Result:
    sums = [(float(np.sum(S.iau(case, T1))), float(np.sum(S.iau(case, T2)))) for case in paper_values.CASES]
    n = sum(u2 < u1 for u1, u2 in sums)
    verdict = REPRODUCED if n == len(sums) else PARTLY if n >= 1 else NOT_REPRODUCED
    return Result(verdict, {"cases with less type-2 effort": f"{n}/{len(sums)}",
                            "ratio type-2/type-1 (sum IAU) per case": [float(_div(u2, u1)) for u1, u2 in sums]})


def _magnitude(kind: str):
    def measure(S) -> Result:
        if S.is_paper:
            raise NotAvailable("compares our numbers with the paper's")
        factors, outside = [], []
        for case in paper_values.CASES:
            for side in (T1, T2):
                vals = S.iae(case, side) if kind == "IAE" else S.iau(case, side)
                for i in range(min(len(vals), 2)):
                    r = float(_div(vals[i], paper_values.value(case, side, metric_column(kind, i + 1))))
                    factors.append(max(r, 1.0 / r) if r > 0 and math.isfinite(r) else math.inf)
                    if factors[-1] > V["MAGNITUDE"]:
                        outside.append(f"case {case} {side} {metric_column(kind, i + 1)}: x{r:.3g}")
        within = len(factors) - len(outside)
        return Result(_count_verdict(within, len(factors)), {
            "within factor 2": f"{within}/{len(factors)}", "largest factor": max([1.0] + factors),
            "outside": "; ".join(outside) or "none"})
    return measure


def _type1_unstable(S) -> Result:
    d2, d3 = S.diverged(2, T1), S.diverged(3, T1)
    nums = {"diverged runs type-1 case 2": d2, "diverged runs type-1 case 3": d3}
    if d2 > 0 or d3 > 0:
        return Result(REPRODUCED if d2 > 0 and d3 > 0 else PARTLY, nums)
    degraded = []
    for case in (2, 3):
        l1, l2 = float(np.max(S.late_error(case, T1))), float(np.max(S.late_error(case, T2)))
        nums.update({f"late max |e| case {case} type-1": l1, f"late max |e| case {case} type-2": l2})
        degraded.append(l1 >= V["NOTABLE"] * l2)
    return Result(PARTLY if all(degraded) else NOT_REPRODUCED, nums, "no type-1 run diverged")


def _type2_robust_delay_hyst(S) -> Result:
    nums, stable, kept = {}, True, True
    s1 = float(np.sum(S.iae(1, T2)))
    for case in (2, 3):
        nd = S.diverged(case, T2)
        q = float(_div(np.sum(S.iae(case, T2)), s1))
        nums.update({f"diverged runs type-2 case {case}": nd, f"sum IAE type-2 case {case}/case 1": q})
        stable, kept = stable and nd == 0, kept and q <= V["RETAIN"]
    return Result(REPRODUCED if stable and kept else PARTLY if stable else NOT_REPRODUCED, nums)


# claims.yaml's `measure: x` is the function `_x` above; one with an `argument` is made for one case or metric
MEASURES = {e["measure"]: globals()["_" + e["measure"]] for e in REGISTER["claims"]}
CLAIMS: List[Claim] = [
    Claim(e["id"], e["section"], e["statement"], e["test"], {k: V[name] for k, name in e["thresholds"].items()},
          MEASURES[e["measure"]](e["argument"]) if "argument" in e else MEASURES[e["measure"]])
    for e in REGISTER["claims"]]


# --------------------------------------------------------------------------- output
def _clean(x):
    """JSON-safe, rounded (JSON_DIGITS significant digits) copy of a number / array / str."""
    if isinstance(x, (np.ndarray, list, tuple)):
        return [_clean(v) for v in np.asarray(x, dtype=object).ravel().tolist()]
    x = x.item() if isinstance(x, np.generic) else x  # numpy's bool, int and float as Python's
    if isinstance(x, float):
        return float(f"{x:.{JSON_DIGITS}g}") if math.isfinite(x) else str(x)  # "nan", "inf", "-inf"
    return x


def _show(x) -> str:
    x = _clean(x)
    if isinstance(x, list):
        return "[" + ", ".join(map(_show, x)) + "]"
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def evaluate(frame: Optional[pd.DataFrame], claims: Sequence[Claim] = None) -> List[dict]:
    """Evaluate every claim on our runs frame and on the paper's own Table 1."""
    ours, paper, out = OursSource(frame) if frame is not None else None, PaperSource(), []
    for c in CLAIMS if claims is None else claims:
        r = c.evaluate(ours) if ours is not None else Result(NOT_TESTED, {}, "no traces")
        p = c.evaluate(paper)
        out.append({"id": c.id, "section": c.section, "statement": c.statement, "test": c.test,
                    "thresholds": {k: _clean(v) for k, v in c.thresholds.items()},
                    "verdict": r.verdict, "statistic": r.statistic,
                    "numbers": {k: _clean(v) for k, v in r.numbers.items()}, "note": r.note,
                    "paper_verdict": p.verdict, "paper_numbers": {k: _clean(v) for k, v in p.numbers.items()},
                    "paper_note": p.note})
    return out


def _numbers_text(nums: dict, note: str) -> str:
    return "; ".join(t for t in ("; ".join(f"{k} = {_show(v)}" for k, v in nums.items()), note) if t)


def claims_markdown(results: List[dict]) -> str:
    """claims.md: templates/claims.md.j2 with a row per claim."""
    counts = {v: sum(1 for r in results if r["verdict"] == v) for v in VERDICTS}
    rows = pd.DataFrame([{
        "id": r["id"], "section": r["section"], "the paper says": f"\"{r['statement']}\"",
        "test and thresholds": r["test"], "verdict (ours)": f"**{r['verdict']}**", "decided on": r["statistic"],
        "numbers that decided it": _numbers_text(r["numbers"], r["note"]),
        "same test on the paper's own Table 1": r["paper_verdict"] + (f" ({paper})" if paper else "")}
        for r, paper in ((r, _numbers_text(r["paper_numbers"], r["paper_note"])) for r in results)])
    return render("claims.md.j2", n=len(results), rows=rows,
                  summary=", ".join(f"{n} {v}" for v, n in counts.items() if n)) + "\n"


def write_claims(frame: Optional[pd.DataFrame], out_dir, files: dict) -> List[dict]:
    """claims.json and claims.md into `files` (path: text); the evaluated claims."""
    results = evaluate(frame)
    files[Path(out_dir) / "claims.json"] = json.dumps(results, indent=2, ensure_ascii=False) + "\n"
    files[Path(out_dir) / "claims.md"] = claims_markdown(results)
    return results
