"""Claims of Sections 5.1-5.4 on synthetic traces: verdicts follow the numbers, and flip with them.

The baseline sweep is "paper-like": constant errors e_i = IAE_i / H and controls
u_i = IAU_i / H, with IAE_i, IAU_i the paper's Table 1 entries, so our IAE/IAU equal the
published ones exactly and every claim the paper's own numbers support must come out the same.
"""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import yaml

from it2exp import traces
from it2exp.report.frame import load
from it2exp.report.output import Output
from it2exp.report import claims as C

from test_report import md_rows

H, DT = 10.0, 0.1
TABLE1 = {  # (case, side): (IAE_1, IAE_2, IAU_1, IAU_2), as printed
    (1, "type-1"): (0.17, 0.19, 63.7, 31.7), (1, "type-2"): (0.14, 0.16, 61.0, 30.0),
    (2, "type-1"): (0.22, 0.76, 66.7, 32.7), (2, "type-2"): (0.15, 0.18, 62.0, 30.5),
    (3, "type-1"): (0.38, 1.99, 71.9, 35.9), (3, "type-2"): (0.17, 0.21, 62.6, 30.8),
}
PAIR = {"type-1": ("type1", "baseline"), "type-2": ("it2", "iait2f")}


def _write(path, case, side, e, u, status):
    t = np.linspace(0.0, H, int(round(H / DT)) + 1)
    e, u = np.asarray(e, float), np.asarray(u, float)
    y_ref = np.sin(t)[:, None] * np.ones(2)
    approx, ctrl = PAIR[side]
    cfg = {"name": f"case{case}", "approximator": {"kind": approx}, "controller": {"kind": ctrl},
           "sim": {"dt": DT, "horizon": H}, "errata": {"metric": "integral"}}
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:  # the runner's writer, so that the report's traces.verify accepts the file
        traces.write_meta(f, config=yaml.safe_dump(cfg), config_hash=traces.config_hash(cfg), seeds=[0],
                          meta={"output_names": ["q1", "q2"], "output_units": ["rad"] * 2,
                                "input_names": ["u1", "u2"], "input_units": ["N m"] * 2})
        uu = np.ones((t.size, 2)) * u
        traces.write_run(f, {"seed": 0, "status": status, "diverged_time": np.nan if status == "ok" else 1.0,
                             "datasets": {"t": t, "y": y_ref + e, "y_ref": y_ref, "u": uu, "u_applied": uu},
                             "metrics": {"IAE": np.abs(e) * H, "IAU": np.abs(u) * H}})


def paper_like():
    """(case, side) -> dict(e, u, status) reproducing Table 1 exactly."""
    return {k: {"e": [v[0] / H, v[1] / H], "u": [v[2] / H, v[3] / H], "status": "ok"}
            for k, v in TABLE1.items()}


def evaluate(tmp_path, cells):
    root = tmp_path / "runs"
    for (case, side), c in cells.items():
        _write(root / f"c{case}{side}" / "traces.h5", case, side, c["e"], c["u"], c["status"])
    return {r["id"]: r for r in C.evaluate(load([root]))}


def scale(cells, key, what, factor):
    cells[key][what] = [factor * v for v in cells[key][what]]
    return cells


# --------------------------------------------------------------------------- baseline
def test_paper_like_traces_give_the_paper_verdicts(tmp_path):
    res = evaluate(tmp_path, paper_like())
    expected = {
        "c1-tracking": "reproduced",          # late |e| = 0.016 <= 5 % of 1
        "c1-similar": "reproduced",           # 0.17/0.14 = 1.21 <= 1.5
        "c1-effort-first-second": "reproduced",
        "c2-type2-retains": "reproduced",     # 0.33/0.30 = 1.1
        "c2-type1-errors": "reproduced",      # 0.76/0.18 = 4.2, 0.76/0.19 = 4.0
        "c2-effort": "reproduced",
        "c3-type1-errors": "reproduced",
        "c3-type2-robust": "reproduced",      # 0.38/0.30 = 1.27
        "c3-effort-much-less": "partly",      # 93.4/107.8 = 0.866 > 0.8: the paper's own numbers
        "t1-orderings": "reproduced",
        "effort-every-case": "reproduced",
        "t1-magnitude-iae": "reproduced",
        "t1-magnitude-iau": "reproduced",
        "s54-type1-unstable": "partly",       # no divergence, late error 0.076 >= 1.5 x 0.018
        "s54-type2-robust": "reproduced",
    }
    assert {k: r["verdict"] for k, r in res.items()} == expected
    for r in res.values():  # wherever Table 1 can answer the test, it agrees with the traces
        if r["paper_verdict"] != "n/a":
            assert r["paper_verdict"] == r["verdict"], r["id"]
    assert res["c3-effort-much-less"]["numbers"]["ratio type-2/type-1 (sum)"] == pytest.approx(93.4 / 107.8, 1e-4)
    assert res["t1-orderings"]["numbers"]["type-2 < type-1"] == "12/12"
    assert res["c1-effort-first-second"]["numbers"]["int_0^1 |u| type-2"] == pytest.approx([6.1, 3.0])


# --------------------------------------------------------------------------- flips
def _swap(cells, case):
    cells[(case, "type-1")], cells[(case, "type-2")] = cells[(case, "type-2")], cells[(case, "type-1")]
    return cells


FLIPS = {
    "case 2 sides swapped": (lambda c: _swap(c, 2),
                             {"c2-type1-errors": "not reproduced", "t1-orderings": "partly",
                              "c2-effort": "not reproduced", "effort-every-case": "partly"}),
    "all cases swapped": (lambda c: _swap(_swap(_swap(c, 1), 2), 3),
                          {"t1-orderings": "not reproduced", "effort-every-case": "not reproduced",
                           "c1-effort-first-second": "not reproduced"}),
    "type-1 case 1 errors x3": (lambda c: scale(c, (1, "type-1"), "e", 3.0),
                                {"c1-similar": "not reproduced", "c2-type1-errors": "partly"}),
    "type-1 case 1 errors x1.6": (lambda c: scale(c, (1, "type-1"), "e", 1.6), {"c1-similar": "partly"}),
    "case 1 type-2 effort above type-1 in the first input only": (
        lambda c: c[(1, "type-2")].__setitem__("u", [6.5, 2.9]) or c,
        {"c1-effort-first-second": "partly", "t1-orderings": "partly"}),
    "every IAE x3": (lambda c: [scale(c, k, "e", 3.0) for k in list(c)] and c,
                     {"t1-magnitude-iae": "not reproduced", "t1-magnitude-iau": "reproduced"}),
    "type-2 case 3 diverged": (lambda c: c[(3, "type-2")].__setitem__("status", "diverged") or c,
                               {"c3-type2-robust": "not reproduced", "s54-type2-robust": "not reproduced"}),
    "type-1 diverged in cases 2 and 3": (
        lambda c: [c[(k, "type-1")].__setitem__("status", "diverged") for k in (2, 3)] and c,
        {"s54-type1-unstable": "reproduced"}),
    "type-1 diverged in case 3 only": (lambda c: c[(3, "type-1")].__setitem__("status", "diverged") or c,
                                       {"s54-type1-unstable": "partly"}),
    "case 3 type-2 effort 0.7 x type-1": (
        lambda c: c[(3, "type-2")].__setitem__("u", [0.7 * v for v in c[(3, "type-1")]["u"]]) or c,
        {"c3-effort-much-less": "reproduced"}),
    "type-2 case 2 errors x1.7": (lambda c: scale(c, (2, "type-2"), "e", 1.7),
                                  {"c2-type2-retains": "partly", "s54-type2-robust": "partly"}),
    "type-2 case 1 late error 12 %": (lambda c: c[(1, "type-2")].__setitem__("e", [0.12, 0.016]) or c,
                                      {"c1-tracking": "partly"}),
}


@pytest.mark.parametrize("name", list(FLIPS))
def test_verdict_flips_when_numbers_contradict_the_claim(tmp_path, name):
    modify, expected = FLIPS[name]
    res = evaluate(tmp_path, modify(paper_like()))
    assert {k: res[k]["verdict"] for k in expected} == expected


def test_missing_cells_are_not_tested(tmp_path):
    cells = {k: v for k, v in paper_like().items() if k[0] == 1}
    res = evaluate(tmp_path, cells)
    assert res["c1-similar"]["verdict"] == "reproduced"
    for cid in ("c2-effort", "c3-type1-errors", "t1-orderings", "t1-magnitude-iae", "s54-type2-robust"):
        assert res[cid]["verdict"] == "not tested", cid
        assert "no traces for case" in res[cid]["note"]


# --------------------------------------------------------------------------- the register itself
def test_claim_register_is_complete_and_states_its_thresholds():
    ids = [c.id for c in C.CLAIMS]
    assert len(ids) == len(set(ids))
    for required in ("c1-similar", "c1-effort-first-second", "c2-type1-errors", "c2-effort",
                     "c3-type1-errors", "c3-effort-much-less", "t1-orderings", "effort-every-case",
                     "t1-magnitude-iae", "t1-magnitude-iau"):
        assert required in ids
    for c in C.CLAIMS:
        assert c.statement and c.test and c.section
        for value in c.thresholds.values():  # every stated threshold appears in the test's wording
            assert f"{value:g}" in c.test or f"{value * 100:g} %" in c.test, (c.id, value)


def test_claims_files_written(tmp_path):
    root = tmp_path / "runs"
    for (case, side), c in paper_like().items():
        _write(root / f"c{case}{side}" / "traces.h5", case, side, c["e"], c["u"], c["status"])
    out = tmp_path / "r"
    files = {}
    results = C.write_claims(load([root]), out, files)
    with Output(dirs=[out]) as output:
        output.publish(files)
    data = json.loads((out / "claims.json").read_text())
    assert [d["id"] for d in data] == [c.id for c in C.CLAIMS]
    assert all(d["verdict"] in C.VERDICTS and d["paper_verdict"] in C.VERDICTS for d in data)
    md = (out / "claims.md").read_text()
    assert [r[0] for r in md_rows(md)[2:]] == [c.id for c in C.CLAIMS]
    assert results == data
