"""The forensic calibration (it2exp/report/calibration.py, readings.py): the metric readings
against closed forms, Table 1's features on hand-built tables, and a planted optimum among
the discrete readings that leaves the continuous grid's numbers as they were."""
from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from it2exp import traces
from it2exp.report import calibration, paper_values
from it2exp.report.readings import features, window_readings

DT = 0.01


# --------------------------------------------------------------------------- the readings
def _abs_sin_integral(x):
    """∫₀ˣ |sin t| dt = 2⌊x/π⌋ + 1 − cos(x mod π)."""
    k = np.floor(x / math.pi)
    return 2 * k + 1 - np.cos(x - k * math.pi)


def _sin2_integral(x):
    return x / 2 - np.sin(2 * x) / 4


def test_readings_of_e_equal_sin_t_match_their_closed_forms():
    t = np.round(np.arange(0, 1001) * DT, 12)
    v = np.abs(np.sin(t))[:, None]
    starts, ends = (0.0, 0.5, 1.0), (3.0, 10.0)
    r = window_readings(t, v, starts, ends)
    for i, a in enumerate(starts):
        for j, b in enumerate(ends):
            kinks = int(b // math.pi) - int(a // math.pi)
            # trapezoid error: (b - a) dt² max|f''| / 12, plus dt²/4 at each kink of |sin| (at kπ)
            bound = (b - a) * DT ** 2 / 12 + kinks * DT ** 2 / 4
            exact = _abs_sin_integral(b) - _abs_sin_integral(a)
            assert abs(r["integral"][i, j, 0] - exact) <= bound
            assert abs(r["mean"][i, j, 0] - exact / (b - a)) <= bound / (b - a)
            ms = (_sin2_integral(b) - _sin2_integral(a)) / (b - a)  # sin² is smooth: |f''| ≤ 2
            assert abs(r["rms"][i, j, 0] ** 2 - ms) <= 2 * DT ** 2 / 12
    # the sum of the samples, no dt, on [0.5, 3] (inside [0, π], so |sin| = sin):
    # Σ_{k=n0}^{n1} sin(kΔ) = [cos((n0 − ½)Δ) − cos((n1 + ½)Δ)] / (2 sin(Δ/2))
    n0, n1 = 50, 300
    closed = (math.cos((n0 - 0.5) * DT) - math.cos((n1 + 0.5) * DT)) / (2 * math.sin(DT / 2))
    assert r["sum"][1, 0, 0] == pytest.approx(closed, rel=1e-12)
    assert r["sum"][0, 0, 0] == pytest.approx(np.sum(np.sin(t[:301])), rel=1e-13)  # t_0 = 0 .. t_300 = 3 inclusive


def test_an_empty_window_reads_nan_and_a_window_off_the_grid_is_refused():
    t = np.arange(0, 101) * DT
    r = window_readings(t, np.ones((101, 2)), (0.0, 0.5), (0.5, 1.0))
    assert np.isnan(r["integral"][1, 0]).all() and np.isnan(r["sum"][1, 0]).all()
    assert r["integral"][0, 1] == pytest.approx([1.0, 1.0]) and r["sum"][0, 1].tolist() == [101.0, 101.0]
    with pytest.raises(ValueError, match="not points of the trace's grid"):
        window_readings(t, np.ones((101, 1)), (0.005,), (1.0,))


# --------------------------------------------------------------------------- the features
PAPER = calibration.PAPER.copy()  # rows: case 1 type-1, case 1 type-2, ...; columns IAE_1, IAE_2, IAU_1, IAU_2


def _with(row, column, value):
    x = PAPER.copy()
    x[row, column] = value
    return x


def test_the_published_table_has_every_feature():
    assert {k: bool(v) for k, v in features(PAPER).items()} == {"a": True, "b": True, "c": True, "d": True}


@pytest.mark.parametrize("table, broken", [
    (_with(3, 2, 70.0), "a"),     # case 2 type-2 IAU_1 70 > type-1's 66.7 (IAU ratio 2.30 also breaks c)
    (_with(1, 1, 0.13), "b"),     # case 1 type-2 IAE_2 0.13 < IAE_1 0.14
    (_with(5, 3, 28.0), "c"),     # case 3 type-2 IAU ratio 62.6 / 28 = 2.24: off 2.0 by 12 %
    (_with(2, 1, 2.5), "d"),      # case 2 type-1 IAE_2 2.5 above case 3's 1.99
])
def test_each_feature_breaks_on_a_table_built_to_break_it(table, broken):
    f = {k: bool(v) for k, v in features(table).items()}
    assert not f[broken]
    expected_broken = {broken, "c"} if broken == "a" else {broken}
    assert {k for k, v in f.items() if not v} == expected_broken


def test_the_ratio_feature_is_within_10_percent_both_ways_and_features_batch():
    inside, outside = _with(0, 3, 63.7 / 2.19), _with(0, 3, 63.7 / 2.21)
    low = _with(0, 3, 63.7 / 1.81)
    batch = features(np.stack([inside, outside, low]))
    assert batch["c"].tolist() == [True, False, True]
    assert batch["a"].shape == (3,)


# --------------------------------------------------------------------------- the grid
def _write_run(root: Path, case, side, spread, delta, scale, drift="eq64", diverged=None, g_min=None):
    """A run whose |e_i| = 2 p_i t / T0 and |u_i| = q_i / T0: at T0 = 10 s, with IAE read as the
    time mean and IAU as the integral from t = 0, its numbers are the paper's (p, q) times `scale`."""
    approx, ctrl = {"type-1": ("type1", "baseline"), "type-2": ("it2", "iait2f")}[side]
    p = [paper_values.TABLE1[case][side][c] * scale for c in ("IAE_1", "IAE_2")]
    q = [paper_values.TABLE1[case][side][c] * scale for c in ("IAU_1", "IAU_2")]
    t = np.linspace(0.0, 30.0, 3001)
    e = np.stack([2 * p[0] * t / 10.0, 2 * p[1] * t / 10.0], axis=1)
    u = np.stack([np.full_like(t, q[0] / 10.0), np.full_like(t, q[1] / 10.0)], axis=1)
    centres = [float(c) for c in np.linspace(-spread, spread, 7)]
    config = {"name": f"case{case}", "approximator": {"kind": approx, "centres": centres, "sigma_is": "std",
                                                       "delta": delta if side == "type-2" else 0.5},
              "controller": {"kind": ctrl, "g_min": g_min}, "sim": {"horizon": 30.0},
              "plant": {"xhat0": [1.0, 0.0, 0.5, 0.0]},
              "errata": {"kc": "corrected", "adapt_sign": "derived", "drift_sign": drift}}
    path = root / f"case{case}" / f"{approx}-{ctrl}" / f"s{spread}-d{delta}-{drift}-g{g_min}"
    path.mkdir(parents=True)
    iae, iau = np.trapezoid(np.abs(e), t, axis=0), np.trapezoid(u, t, axis=0)
    with h5py.File(path / "traces.h5", "w") as h5:
        traces.write_meta(h5, config=yaml.safe_dump(config), config_hash=traces.config_hash(config), seeds=[0])
        run = {"seed": 0, "status": "ok", "datasets": {"t": t, "y": e, "y_ref": np.zeros_like(e), "u": u},
               "metrics": {"IAE": iae, "IAU": iau}}
        if diverged is not None:  # the traces of a run that diverged at t = `diverged`
            e[t >= diverged], u[t >= diverged] = np.nan, np.nan
            run.update(status="diverged", diverged_time=diverged, metrics={"IAE": np.full(2, np.nan), "IAU": np.full(2, np.nan)})
        traces.write_run(h5, run)


def _grid(root: Path, drift: str, exact_at, diverged_at=None, projected=False):
    """Cases 1-3 x s in {3, 1.5} x (type-1, type-2 at delta in {0.5, 1}); `diverged_at`: the
    (case, s, delta) whose type-2 run diverges at t = 7 s; `projected`: type-1 also as the
    baseline (9b) (g_min = 0.1), 1.5x the paper's."""
    for case in (1, 2, 3):
        for spread in (3.0, 1.5):
            _write_run(root, case, "type-1", spread, None, 1.0 if (spread, None) in exact_at else 1.5, drift)
            if projected:
                _write_run(root, case, "type-1", spread, None, 1.5, drift, g_min=0.1)
            for delta in (0.5, 1.0):
                _write_run(root, case, "type-2", spread, delta, 1.0 if (spread, delta) in exact_at else 1.5, drift,
                           diverged=7.0 if (case, spread, delta) == diverged_at else None)


def test_a_planted_discrete_optimum_is_found_and_the_continuous_grid_is_unchanged(tmp_path):
    """eq64 runs are 1.5x the paper's everywhere but (s = 3, type-1) and (s = 3, delta = 1); eq65
    runs are exact at s = 3, delta = 1 on both sides (and case 1's at s = 3, delta = 0.5 diverges
    at 7 s): the best is eq65 at T = 10 s, IAE the mean,
    IAU the integral, from t = 0, with every feature; the eq64 combinations keep the residuals
    of a grid loaded without the eq65 runs."""
    _grid(tmp_path / "eq64", "eq64", {(3.0, None)}, projected=True)
    _grid(tmp_path / "eq65", "eq65", {(3.0, None), (3.0, 1.0)}, diverged_at=(1, 3.0, 0.5))
    out = tmp_path / "calibration.md"
    r = calibration.write([tmp_path], out, experiments=str(tmp_path / "exp"), horizons=(5.0, 10.0, 20.0),
                          starts=(0.0, 1.0))
    b = r["best"]
    assert (b["drift_sign"], b["spread"], b["delta"], b["horizon"], b["iae"], b["iau"], b["start"]) == \
        ("eq65", 3.0, 1.0, 10.0, "mean", "integral", 0.0)
    assert b["residual"] == pytest.approx(0.0, abs=1e-20) and all(b[k] for k in "abcd") and b["baseline"] == "9"
    # (9) reads as 9 beside 9b's g_min in one column (None there becomes NaN)
    assert set(r["rows"]["baseline"]) == {"9", "9b (g_min = 0.1)"}
    np.testing.assert_allclose(r["numbers"][0], calibration.PAPER, rtol=1e-12)
    # adding the discrete reading leaves every eq64 combination's residual as it was
    alone = calibration.grid(calibration.load([tmp_path / "eq64"], (5.0, 10.0, 20.0), (0.0, 1.0)))[0]
    keys = list(calibration.SETTINGS)
    both = r["rows"][r["rows"]["drift_sign"] == "eq64"].merge(alone, on=keys, suffixes=("", "_alone"))
    assert len(both) == len(alone) > 0 and (both["residual"] == both["residual_alone"]).all()
    # the continuous grid's best (eq64, IAE the mean): 1.5x on the type-2 side, exact on the type-1 side
    # the diverged run (s = 3, delta = 0.5, eq65) makes every window that reaches t = 7 s infinite
    at = r["rows"][(r["rows"]["drift_sign"] == "eq65") & (r["rows"]["spread"] == 3.0) & (r["rows"]["delta"] == 0.5)]
    assert np.isinf(at.loc[at["horizon"] >= 10.0, "residual"]).all() and np.isfinite(at.loc[at["horizon"] == 5.0, "residual"]).all()
    cont = r["rows"].iloc[calibration.named(r["rows"])["continuous best"]]
    assert cont["drift_sign"] == "eq64" and cont["residual"] == pytest.approx(math.log(1.5) ** 2 / 2, rel=1e-9)
    text = out.read_text()
    assert "### drift sign (errata 3)" in text and "## The ten best combinations" in text
    # 42 runs (eq64: 3 cases x 2 spreads x (9, 9b, 2 deltas); eq65: without 9b), one diverged
    assert "Grid: 42 simulated runs (1 of them diverge before the longest horizon)" in text
    assert "- **all four**: " in text and "- **(b) and (c)**: " in text
    assert (tmp_path / "calibration_log_ratio.png").read_bytes()[:4] == b"\x89PNG"
    exp = yaml.safe_load((tmp_path / "exp" / "calibrated_case3.yaml").read_text())
    assert exp["defaults"][0] == "case3" and exp["sim"]["horizon"] == 10 and exp["errata"]["drift_sign"] == "eq65"
    assert exp["errata"]["metric"] == "integral" and exp["approximator"]["delta"] == 1
    assert exp["approximator"]["centres"] == [-3, -2, -1, 0, 1, 2, 3] and exp["plant"]["xhat0"] == [1, 0, 0.5, 0]


@pytest.mark.slow
def test_the_calibration_sweep_runs_what_it2exp_run_would(tmp_path):
    """benchmarks/calibration_sweep.py (one composition per group choice, the values set on a
    copy) gives the runs `api.simulate` gives for the same overrides, bit for bit."""
    import subprocess
    import sys

    import pandas as pd

    from it2exp import api
    from conftest import REPO

    args = ["experiment=case2", "approximator=type1", "controller=baseline,baseline_projected",
            "errata.drift_sign=eq64,eq65", "sim.horizon=0.2"]
    subprocess.run([sys.executable, str(REPO / "benchmarks" / "calibration_sweep.py"), str(tmp_path), *args],
                   check=True, cwd=REPO)
    for controller in ("baseline", "baseline_projected"):
        for drift in ("eq64", "eq65"):
            job = f"controller={controller},errata.drift_sign={drift}"
            stored = pd.read_csv(tmp_path / "case2" / "type1-baseline" / job / "metrics.csv")
            ours = api.simulate(["experiment=case2", "approximator=type1", f"controller={controller}",
                                 f"errata.drift_sign={drift}", "sim.horizon=0.2"], seeds=[0]).metrics
            for col in ("IAE_1", "IAE_2", "IAU_1", "IAU_2"):
                assert stored[col].iloc[0] == ours[col].iloc[0]
            overrides = yaml.safe_load((tmp_path / "case2" / "type1-baseline" / job / ".hydra" / "overrides.yaml").read_text())
            assert f"controller={controller}" in overrides and f"errata.drift_sign={drift}" in overrides


# --------------------------------------------------------------------------- the committed page
PAGE = Path(__file__).resolve().parents[1] / "reports" / "calibration.md"


def _quoted_best():
    """The committed page's best combination (its settings line) and its 24 numbers (the
    'best: ours' column of the Table 1 section)."""
    import re

    text = PAGE.read_text(encoding="utf-8")
    line = next(l for l in text.splitlines() if l.startswith("- **best** ("))
    reading = dict(re.findall(r"(IAE|IAU|from \[s\]|T \[s\]): ([^;)]+)", line))
    table = text[text.index("## Table 1 at the best"):text.index("## Identifiability")]
    rows = [[c.strip() for c in l.strip().strip("|").split("|")] for l in table.splitlines() if l.startswith("|")]
    column = rows[0].index("best: ours")
    numbers = {(int(r[0]), r[1], r[2]): float(r[column]) for r in rows[2:]}
    return reading, numbers


def _reading(name, t, v, start, end):
    """A reading of v (N, 2) on [start, end], by numpy (the oracle of readings.window_readings)."""
    inside = (t >= start - 1e-9) & (t <= end + 1e-9)
    t, v = t[inside], v[inside]
    return {"integral": np.trapezoid(v, t, axis=0), "mean": np.trapezoid(v, t, axis=0) / (end - start),
            "rms": np.sqrt(np.trapezoid(v ** 2, t, axis=0) / (end - start)), "sum": v.sum(axis=0)}[name]


@pytest.mark.slow
@pytest.mark.parametrize("case", [1, 2, 3])
def test_the_calibrated_experiments_give_the_pages_best_numbers(case):
    """conf/experiment/calibrated_case{n}.yaml, run afresh (type-2: it2 + iait2f; type-1 as its
    header says), read by numpy as the page's best line names, give the page's best column
    to its 4 printed digits: the experiments, the page and the grid's 30 s runs agree."""
    from it2exp.compose import compose
    from it2exp.experiment import run_batch

    reading, quoted = _quoted_best()
    header = (Path(__file__).resolve().parents[1] / "conf" / "experiment" / f"calibrated_case{case}.yaml").read_text()
    type1 = next(l for l in header.splitlines() if "approximator=type1" in l).split("calibrated_case")[1].split()[1:3]
    start, end = float(reading["from [s]"]), float(reading["T [s]"])
    for side, extra in (("type-2", []), ("type-1", type1)):
        run = run_batch(compose([f"experiment=calibrated_case{case}", *extra]), [0])[0]
        assert run["status"] == "ok" and run["datasets"]["t"][-1] == pytest.approx(end)
        d = run["datasets"]
        ours = np.concatenate([_reading(reading["IAE"].strip(), d["t"], np.abs(d["y"] - d["y_ref"]), start, end),
                               _reading(reading["IAU"].strip(), d["t"], np.abs(d["u"]), start, end)])
        for value, column in zip(ours, ("IAE_1", "IAE_2", "IAU_1", "IAU_2")):
            printed = quoted[(case, side, column)]
            assert float(f"{value:.4g}") == pytest.approx(printed, rel=1e-12), (side, column, value, printed)
