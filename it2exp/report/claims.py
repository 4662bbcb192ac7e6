"""The claims of Sections 5.1-5.4 as data, each with the measurement that tests it and a verdict.

Every claim entry holds: `id`, the paper's `statement` (quoted), the `test` in words, its
`thresholds` (fixed here, from the wording, before looking at any result), and `measure`,
a function of a `Source` (our collected traces, or the paper's own Table 1) that returns
the verdict and the numbers that decided it.

Verdicts: `reproduced` | `partly` | `not reproduced`; `not tested` when a cell the test
needs has no traces; `n/a` when the paper's own Table 1 cannot answer the test (e.g. it
needs a trace).

Vocabulary (the thresholds, one place):
  - "similar":            ratio between the two within a factor SIMILAR (1.5) either way;
                          `partly` within SIMILAR_PARTLY (2).
  - "notably larger":     at least NOTABLE (1.5) times the other value.
  - "retains performance": sum of IAE at most RETAIN (1.5) times case 1's; `partly` up to 2.
  - "less effort":        IAU type-2 < IAU type-1 in every output (`partly`: only the sum).
  - "much less effort":   type-2 sum of IAU at most MUCH_LESS (0.8) times type-1's, and less
                          in every output; `partly` if merely less in the sum.
  - "desired tracking":   max |e_i| over the last LATE_WINDOW (5 s, or half the horizon when
                          shorter) at most TRACK_TOL (5 %) of max |y_ref,i|; `partly` up to 20 %.
  - magnitudes:           ours/paper within [1/MAGNITUDE, MAGNITUDE], MAGNITUDE = 2.
  - counts (orderings, magnitudes): `reproduced` if all hold, `partly` if at least half.

Measures of our traces, each a robust statistic over a cell's replicas (its runs; `make
reproduce` moves x(0) by 1e-12 per replica, see `replicas`), since one run of an erratic cell
is one sample: IAE/IAU are the medians over the replicas of the stored per-run attributes, in
the reading the config's `errata.metric` selects (integral, or its time mean; errata item 8),
a diverged replica counting as inf (it has no finite integral), so the median is inf when
half of them or more diverged. "Diverged" tests use the share of replicas that diverged.
Windowed effort integral_{t0}^{t1} |u_i| dt uses the commanded `u` (trapezoid rule, median
over replicas; inf for a run not finite in the window). Late error is the median over
replicas (inf for a diverged one). Each verdict states the statistics it was decided on
(`statistic`). The paper's Table 1, read as a source, has finite entries in every cell,
which we read as "no diverged run".
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
import pandas as pd
import yaml

from . import paper_values
from .cells import PAIR, metric_column
from .frame import cell_runs, horizon, representative, table_values, traces_of
from .render import render

# ---- thresholds (fixed from the wording; see module docstring)
SIMILAR = 1.5
SIMILAR_PARTLY = 2.0
NOTABLE = 1.5
RETAIN = 1.5
RETAIN_PARTLY = 2.0
MUCH_LESS = 0.8
MAGNITUDE = 2.0
TRACK_TOL = 0.05
TRACK_PARTLY = 0.20
LATE_WINDOW = 5.0
FIRST_SECOND = 1.0
PARTLY_FRACTION = 0.5

T1, T2 = "type-1", "type-2"
REPRODUCED, PARTLY, NOT_REPRODUCED = "reproduced", "partly", "not reproduced"
NOT_TESTED, NA = "not tested", "n/a"
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, NOT_TESTED, NA)


class NotAvailable(Exception):
    """The source cannot provide a quantity the test needs (missing cell, or no trace)."""


# --------------------------------------------------------------------------- sources
class OursSource:
    """Our reproduction: quantities measured on the runs frame (and the traces of its cells)."""
    name = "ours"
    is_paper = False

    def __init__(self, frame: pd.DataFrame):
        self.frame = frame
        self._used: List[str] = []

    def begin(self) -> None:
        self._used = []

    def statistics(self) -> str:
        """The statistics the measures read since `begin`, in order of first use."""
        return "; ".join(self._used)

    def _use(self, what: str) -> None:
        if what not in self._used:
            self._used.append(what)

    def _cell(self, case: int, side: str) -> pd.DataFrame:
        rows = cell_runs(self.frame, case, PAIR[side])
        if rows.empty:
            raise NotAvailable(f"no traces for case {case} {side}")
        return rows

    def _traces(self, rows: pd.DataFrame) -> list:
        return traces_of(rows, ("t", "y", "y_ref", "u"))

    def _integral(self, case, side, kind):
        rows = self._cell(case, side)
        self._use(f"median over replicas of {kind} (a diverged replica = inf)")
        diverged = int((rows["status"] != "ok").sum())
        values = table_values(self.frame, rows, kind)
        runs = np.vstack([values, np.full((diverged, values.shape[1]), np.inf)])
        return np.median(runs, axis=0)

    def iae(self, case: int, side: str) -> np.ndarray:
        return self._integral(case, side, "IAE")

    def iau(self, case: int, side: str) -> np.ndarray:
        return self._integral(case, side, "IAU")

    def diverged(self, case: int, side: str) -> int:
        self._use("share of replicas diverged")
        return int((self._cell(case, side)["status"] != "ok").sum())

    def n_runs(self, case: int, side: str) -> int:
        return len(self._cell(case, side))

    def effort(self, case: int, side: str, t0: float, t1: float) -> np.ndarray:
        """Median over runs of integral_{t0}^{t1} |u_i| dt (commanded u, trapezoid rule)."""
        rows = self._cell(case, side)
        self._use(f"median over replicas of int_{t0:g}^{t1:g} |u| dt")
        vals = []
        for r in self._traces(rows):
            mask = (r["t"] >= t0 - 1e-9) & (r["t"] <= t1 + 1e-9)
            u = np.abs(r["u"][mask])
            if mask.sum() < 2 or not np.isfinite(u).all():
                vals.append(np.full(r["u"].shape[1], np.inf))
            else:
                tt = r["t"][mask]
                vals.append(np.sum(0.5 * (u[1:] + u[:-1]) * np.diff(tt)[:, None], axis=0))
        return np.median(vals, axis=0)

    def late_error(self, case: int, side: str) -> np.ndarray:
        """Median over runs of max |e_i| over the last LATE_WINDOW s (half the horizon if shorter)."""
        rows = self._cell(case, side)
        self._use("median over replicas of the late max |e| (a diverged replica = inf)")
        window = min(LATE_WINDOW, 0.5 * horizon(self.frame, rows))
        vals = []
        for ok, r in zip(rows["status"] == "ok", self._traces(rows)):
            mask = r["t"] >= r["t"][-1] - window - 1e-9
            e = np.abs((r["y"] - r["y_ref"])[mask])
            vals.append(e.max(axis=0) if ok and np.isfinite(e).all() else np.full(e.shape[1], np.inf))
        return np.median(vals, axis=0)

    def ref_amplitude(self, case: int, side: str) -> np.ndarray:
        self._use("max |y_ref| (the same reference in every replica)")
        rows = self._cell(case, side)
        rep = self._traces(representative(rows))[0]
        return np.nanmax(np.abs(rep["y_ref"]), axis=0)


class PaperSource:
    """The paper's own Table 1 as a source: IAE/IAU only; no traces."""
    name = "paper"
    is_paper = True
    m = 2

    def begin(self) -> None:
        pass

    def statistics(self) -> str:
        return "the values printed in the paper's Table 1"

    def _row(self, case, side, kind):
        if case not in paper_values.TABLE1:
            raise NotAvailable(f"the paper has no case {case}")
        return np.array([paper_values.value(case, side, metric_column(kind, i + 1)) for i in range(self.m)], float)

    def iae(self, case, side):
        return self._row(case, side, "IAE")

    def iau(self, case, side):
        return self._row(case, side, "IAU")

    def diverged(self, case, side):
        self._row(case, side, "IAE")
        return 0  # finite Table 1 entries read as "no diverged run"

    def n_runs(self, case, side):
        return 1

    def effort(self, *a, **k):
        raise NotAvailable("needs the control signal trace (Fig. 8), not in Table 1")

    def late_error(self, *a, **k):
        raise NotAvailable("needs the tracking error trace, not in Table 1")

    def ref_amplitude(self, *a, **k):
        raise NotAvailable("needs the reference trace")


# --------------------------------------------------------------------------- helpers
def _div(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.divide(np.asarray(a, float), np.asarray(b, float))


def _graded(value: float, reproduced_at: float, partly_at: float, holds: bool = True) -> str:
    """`reproduced` when `holds` and value <= reproduced_at, `partly` when `holds` and value <=
    partly_at, else `not reproduced` (a NaN value is neither)."""
    if holds and value <= reproduced_at:
        return REPRODUCED
    if holds and value <= partly_at:
        return PARTLY
    return NOT_REPRODUCED


def _less(b: np.ndarray, a: np.ndarray) -> str:
    """`reproduced` when b < a in every channel, `partly` when only in the sum, else `not reproduced`."""
    if np.all(b < a):
        return REPRODUCED
    return PARTLY if np.sum(b) < np.sum(a) else NOT_REPRODUCED


def _count_verdict(n_ok: int, n: int) -> str:
    if n_ok == n:
        return REPRODUCED
    if n_ok >= PARTLY_FRACTION * n:
        return PARTLY
    return NOT_REPRODUCED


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
    dev = float(np.nanmax(np.maximum(r, _div(1.0, r)))) if np.isfinite(r).all() else math.inf
    v = _graded(dev, SIMILAR, SIMILAR_PARTLY, holds=bool(np.isfinite(r).all()))
    return Result(v, {"IAE type-1": a, "IAE type-2": b, "ratio type-1/type-2": r,
                      "largest factor either way": dev})


def _effort_first_second(S) -> Result:
    e1, e2 = S.effort(1, T1, 0.0, FIRST_SECOND), S.effort(1, T2, 0.0, FIRST_SECOND)
    return Result(_less(e2, e1), {"int_0^1 |u| type-1": e1, "int_0^1 |u| type-2": e2,
                      "ratio type-2/type-1 (sum)": float(_div(np.sum(e2), np.sum(e1)))})


def _tracking_case1(S) -> Result:
    late, amp, nd = S.late_error(1, T2), S.ref_amplitude(1, T2), S.diverged(1, T2)
    rel = _div(late, amp)
    v = _graded(float(np.max(rel)), TRACK_TOL, TRACK_PARTLY, holds=nd == 0)
    return Result(v, {"late max |e| type-2": late, "max |y_ref|": amp, "relative": rel,
                      "diverged runs": nd})


def _retains(case: int):
    def measure(S) -> Result:
        sk, s1 = float(np.sum(S.iae(case, T2))), float(np.sum(S.iae(1, T2)))
        q = float(_div(sk, s1))
        nd = S.diverged(case, T2)
        v = _graded(q, RETAIN, RETAIN_PARTLY, holds=nd == 0)
        return Result(v, {f"sum IAE type-2 case {case}": sk, "sum IAE type-2 case 1": s1,
                          "ratio": q, "diverged runs": nd})
    return measure


def _type1_errors(case: int):
    def measure(S) -> Result:
        t1k, t2k, t11 = S.iae(case, T1), S.iae(case, T2), S.iae(1, T1)
        a = float(np.max(_div(t1k, t2k)))
        b = float(np.max(_div(t1k, t11)))
        n = int(a >= NOTABLE) + int(b >= NOTABLE)
        v = {2: REPRODUCED, 1: PARTLY, 0: NOT_REPRODUCED}[n]
        return Result(v, {f"IAE type-1 case {case}": t1k, f"IAE type-2 case {case}": t2k,
                          "IAE type-1 case 1": t11,
                          "max_i type-1/type-2": a, f"max_i type-1 case {case}/case 1": b})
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
    v = _graded(q, RETAIN, math.inf, holds=nd == 0)
    return Result(v, {"diverged runs type-2 case 3": nd, "sum IAE type-2 case 3": s3,
                      "sum IAE type-2 case 1": s1, "ratio": q})


def _much_less_effort_case3(S) -> Result:
    u1, u2 = S.iau(3, T1), S.iau(3, T2)
    q = float(_div(np.sum(u2), np.sum(u1)))
    every = bool(np.all(u2 < u1))
    if every and q <= MUCH_LESS:
        v = REPRODUCED
    elif q < 1.0:
        v = PARTLY
    else:
        v = NOT_REPRODUCED
    return Result(v, {"IAU type-1": u1, "IAU type-2": u2, "ratio type-2/type-1 (sum)": q})


def _orderings(S) -> Result:
    failed, n, n_ok = [], 0, 0
    for case in paper_values.CASES:
        for kind, get in (("IAE", S.iae), ("IAU", S.iau)):
            a, b = get(case, T1), get(case, T2)
            for i in range(len(a)):
                n += 1
                if b[i] < a[i]:
                    n_ok += 1
                else:
                    failed.append(f"case {case} {metric_column(kind, i + 1)}")
    return Result(_count_verdict(n_ok, n), {"type-2 < type-1": f"{n_ok}/{n}",
                                            "failed": ", ".join(failed) or "none"})


def _effort_every_case(S) -> Result:
    ok, ratios = [], []
    for case in paper_values.CASES:
        u1, u2 = float(np.sum(S.iau(case, T1))), float(np.sum(S.iau(case, T2)))
        ok.append(u2 < u1)
        ratios.append(float(_div(u2, u1)))
    n = sum(ok)
    v = REPRODUCED if n == len(ok) else (PARTLY if n >= 1 else NOT_REPRODUCED)
    return Result(v, {"cases with less type-2 effort": f"{n}/{len(ok)}",
                      "ratio type-2/type-1 (sum IAU) per case": ratios})


def _magnitude(kind: str):
    def measure(S) -> Result:
        if S.is_paper:
            raise NotAvailable("compares our numbers with the paper's")
        within, n, worst, outside = 0, 0, 1.0, []
        for case in paper_values.CASES:
            for side in (T1, T2):
                vals = S.iae(case, side) if kind == "IAE" else S.iau(case, side)
                for i in range(min(len(vals), 2)):
                    p = paper_values.value(case, side, metric_column(kind, i + 1))
                    r = float(_div(vals[i], p))
                    n += 1
                    f = max(r, 1.0 / r) if r > 0 and math.isfinite(r) else math.inf
                    worst = max(worst, f)
                    if f <= MAGNITUDE:
                        within += 1
                    else:
                        outside.append(f"case {case} {side} {metric_column(kind, i + 1)}: x{r:.3g}")
        return Result(_count_verdict(within, n), {"within factor 2": f"{within}/{n}",
                                                  "largest factor": worst,
                                                  "outside": "; ".join(outside) or "none"})
    return measure


def _type1_unstable(S) -> Result:
    d2, d3 = S.diverged(2, T1), S.diverged(3, T1)
    nums = {"diverged runs type-1 case 2": d2, "diverged runs type-1 case 3": d3}
    if d2 > 0 and d3 > 0:
        return Result(REPRODUCED, nums)
    if (d2 > 0) != (d3 > 0):
        return Result(PARTLY, nums)
    degraded = []
    for case in (2, 3):
        l1, l2 = float(np.max(S.late_error(case, T1))), float(np.max(S.late_error(case, T2)))
        nums[f"late max |e| case {case} type-1"] = l1
        nums[f"late max |e| case {case} type-2"] = l2
        degraded.append(l1 >= NOTABLE * l2)
    return Result(PARTLY if all(degraded) else NOT_REPRODUCED, nums,
                  "no type-1 run diverged")


def _type2_robust_delay_hyst(S) -> Result:
    nums, stable, kept = {}, True, True
    s1 = float(np.sum(S.iae(1, T2)))
    for case in (2, 3):
        nd = S.diverged(case, T2)
        q = float(_div(np.sum(S.iae(case, T2)), s1))
        nums[f"diverged runs type-2 case {case}"] = nd
        nums[f"sum IAE type-2 case {case}/case 1"] = q
        stable &= nd == 0
        kept &= q <= RETAIN
    v = REPRODUCED if stable and kept else (PARTLY if stable else NOT_REPRODUCED)
    return Result(v, nums)


MEASURES = {"tracking_case1": _tracking_case1, "similar_case1": _similar_case1,
            "effort_first_second": _effort_first_second, "retains": _retains, "type1_errors": _type1_errors,
            "less_effort": _less_effort, "type2_robust_case3": _type2_robust_case3,
            "much_less_effort_case3": _much_less_effort_case3, "orderings": _orderings,
            "effort_every_case": _effort_every_case, "magnitude": _magnitude, "type1_unstable": _type1_unstable,
            "type2_robust_delay_hyst": _type2_robust_delay_hyst}


def _claims() -> List[Claim]:
    """The claims as declared in claims.yaml (next to this module): their words there, their
    thresholds and measures here."""
    entries = yaml.safe_load((Path(__file__).with_name("claims.yaml")).read_text(encoding="utf-8"))
    out = []
    for e in entries:
        measure = MEASURES[e["measure"]]
        if "argument" in e:  # a measure made for one case or one metric
            measure = measure(e["argument"])
        thresholds = {key: globals()[constant] for key, constant in e["thresholds"].items()}
        out.append(Claim(e["id"], e["section"], e["statement"], e["test"], thresholds, measure))
    return out


CLAIMS: List[Claim] = _claims()


# --------------------------------------------------------------------------- output
# 4, not more: the stable cells' replicas agree to ~1e-5 relative (reports/replicas.csv), so a
# 5th or 6th digit of claims.json could differ on another machine; the verdicts use full precision
JSON_DIGITS = 4

def _clean(x):
    """JSON-safe, rounded (JSON_DIGITS significant digits) copy of a number / array / str."""
    if isinstance(x, (np.ndarray, list, tuple)):
        return [_clean(v) for v in np.asarray(x, dtype=object).ravel().tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return float(f"{x:.{JSON_DIGITS}g}")
    return x


def _show(x) -> str:
    x = _clean(x)
    if isinstance(x, list):
        return "[" + ", ".join(_show(v) for v in x) + "]"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def evaluate(frame: Optional[pd.DataFrame], claims: Sequence[Claim] = None) -> List[dict]:
    """Evaluate every claim on our runs frame and on the paper's own Table 1."""
    claims = CLAIMS if claims is None else claims
    ours = OursSource(frame) if frame is not None else None
    paper = PaperSource()
    out = []
    for c in claims:
        r = c.evaluate(ours) if ours is not None else Result(NOT_TESTED, {}, "no traces")
        p = c.evaluate(paper)
        out.append({
            "id": c.id, "section": c.section, "statement": c.statement, "test": c.test,
            "thresholds": {k: _clean(v) for k, v in c.thresholds.items()},
            "verdict": r.verdict, "statistic": r.statistic,
            "numbers": {k: _clean(v) for k, v in r.numbers.items()}, "note": r.note,
            "paper_verdict": p.verdict, "paper_numbers": {k: _clean(v) for k, v in p.numbers.items()},
            "paper_note": p.note,
        })
    return out


def _numbers_text(nums: dict, note: str) -> str:
    text = "; ".join(f"{k} = {_show(v)}" for k, v in nums.items())
    return "; ".join(t for t in (text, note) if t)


def claims_markdown(results: List[dict]) -> str:
    """claims.md: templates/claims.md.j2 with a row per claim."""
    counts = {v: sum(1 for r in results if r["verdict"] == v) for v in VERDICTS}
    rows = pd.DataFrame([{
        "id": r["id"], "section": r["section"], "the paper says": f"\"{r['statement']}\"",
        "test and thresholds": r["test"], "verdict (ours)": f"**{r['verdict']}**", "decided on": r["statistic"],
        "numbers that decided it": _numbers_text(r["numbers"], r["note"]),
        "same test on the paper's own Table 1": r["paper_verdict"] + (
            f" ({_numbers_text(r['paper_numbers'], r['paper_note'])})" if r["paper_numbers"] or r["paper_note"] else "")}
        for r in results])
    return render("claims.md.j2", n=len(results), rows=rows,
                  summary=", ".join(f"{n} {v}" for v, n in counts.items() if n)) + "\n"


def write_claims(frame: Optional[pd.DataFrame], out_dir, files: dict) -> List[dict]:
    """claims.json and claims.md into `files` (path: text); the evaluated claims."""
    results = evaluate(frame)
    out = Path(out_dir)
    files[out / "claims.json"] = json.dumps(results, indent=2, ensure_ascii=False) + "\n"
    files[out / "claims.md"] = claims_markdown(results)
    return results
