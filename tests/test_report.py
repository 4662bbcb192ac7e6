"""The report stage on synthetic traces written here with h5py (the traces.h5 contract, docs/design.md).

Each synthetic run has a constant tracking error e_i and a constant control u_i on
t in [0, H], so IAE_i = |e_i| H and IAU_i = |u_i| H in closed form; the tests compute
the expected table entries from these numbers, independently of the report code.
"""
from __future__ import annotations

import csv
import io
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from it2exp import traces
from it2exp.report import cli, figures, reproduce
from it2exp.report.frame import load
from it2exp.report.frame import cell_runs
from it2exp.report.output import Output


def md_rows(text: str) -> list:
    """The stripped cells of every Markdown table row in `text` (header and rule rows too)."""
    return [[c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            for line in text.splitlines() if line.startswith("|")]

H = 2.0   # horizon [s]
DT = 0.05

# Table 1 as printed in the paper (typed here again, independently of paper_values.py)
PAPER = {
    (1, "Type-1"): ["0.17", "0.19", "63.7", "31.7"],
    (1, "Type-2"): ["0.14", "0.16", "61", "30"],
    (2, "Type-1"): ["0.22", "0.76", "66.7", "32.7"],
    (2, "Type-2"): ["0.15", "0.18", "62.0", "30.5"],
    (3, "Type-1"): ["0.38", "1.99", "71.9", "35.9"],
    (3, "Type-2"): ["0.17", "0.21", "62.6", "30.8"],
}
CELLS = [(a, c) for a in ("it2", "type1") for c in ("iait2f", "baseline")]


def write_traces(path, *, name, approximator, controller, e, u, horizon=H, dt=DT, seeds=(0,),
                 status=None, metric="integral", names=None, offsets=None, fingerprint=None, iae=None):
    """One traces.h5 through the runner's writer (traces.write_meta, write_run): constant
    error e (m,) and control u (m,) in every run; `offsets[k]` added to run k's y; `iae`
    stored instead of |e| H (a writer whose metrics disagree with its traces)."""
    e, u = np.atleast_1d(np.asarray(e, float)), np.atleast_1d(np.asarray(u, float))
    m = e.size
    t = np.linspace(0.0, horizon, int(round(horizon / dt)) + 1)
    y_ref = np.sin(t)[:, None] * np.ones(m)
    uu = np.ones((t.size, m)) * u
    number = {"case1": 1, "case2": 2, "case3": 3}.get(name, 1)  # the paper's switches (Sec. 5.1-5.3)
    config = {"name": name, "approximator": {"kind": approximator}, "controller": {"kind": controller},
              "delay": {"kind": "sinusoidal" if number >= 2 else "none"}, "hysteresis": {"enabled": number == 3},
              "sim": {"dt": dt, "horizon": horizon}, "errata": {"metric": metric}}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = names or [f"q{i + 1}" for i in range(m)]
    meta = {"output_names": names, "output_units": ["rad"] * m, "input_names": [f"tau{i + 1}" for i in range(m)],
            "input_units": ["N m"] * m, "state_names": [f"x{i + 1}" for i in range(2 * m)],
            "state_units": ["-"] * (2 * m)}
    same_code = {} if fingerprint is None else {"code_fingerprint": fingerprint}
    with h5py.File(path, "w") as f:
        traces.write_meta(f, config=yaml.safe_dump(config), config_hash=traces.config_hash(config), meta=meta,
                          seeds=list(seeds), **same_code)
        for k, seed in enumerate(seeds):
            st = status[k] if status else "ok"
            iau = np.abs(u) * horizon
            iae = np.abs(e) * horizon if iae is None else np.asarray(iae, float)
            y = y_ref + e + (offsets[k] if offsets else 0.0)
            traces.write_run(f, {"seed": seed, "status": st, "diverged_time": np.nan if st == "ok" else 1.0,
                                 "datasets": {"t": t, "y": y, "y_ref": y_ref, "u": uu, "u_applied": uu,
                                              "x": np.zeros((t.size, 2 * m)), "x_hat": np.zeros((t.size, 2 * m))},
                                 "metrics": {"IAE": iae, "IAU": iau, "IAE_mean": iae / horizon,
                                             "IAU_mean": iau / horizon, "RMSE": np.abs(e),
                                             "max_err_last5": np.abs(e)}}, same_code)
    return path


def synthetic_sweep(root, m=2, scale=None):
    """12 cells; errors e = (0.01 k, 0.02 k), controls u = (10 + k, 5 + k), k = cell index."""
    values = {}
    k = 0
    for case in (1, 2, 3):
        for approx, ctrl in CELLS:
            k += 1
            e = [0.01 * k * (i + 1) for i in range(m)]
            u = [10.0 + k + i for i in range(m)]
            # a misleading path: the cell must come from the config inside the file
            write_traces(Path(root) / f"dir{k:02d}" / "traces.h5", name=f"case{case}",
                         approximator=approx, controller=ctrl, e=e, u=u)
            values[(case, approx, ctrl)] = (e, u)
    return values


def fake_backlash(v, alpha, c, b1, w0=0.0):
    """Stand-in for it2exp.hysteresis.backlash (explicit Euler on (4)), for the figure test only."""
    v = np.asarray(v, float)
    w = np.empty_like(v)
    w[0] = w0
    for k in range(1, v.size):
        dv = v[k] - v[k - 1]
        w[k] = w[k - 1] + alpha * abs(dv) * (c * v[k - 1] - w[k - 1]) + b1 * dv
    return w


def _backlash():
    try:
        from it2exp.hysteresis import backlash
        return backlash
    except ImportError:
        return fake_backlash


def _csv(path):
    return list(csv.DictReader(io.StringIO(Path(path).read_text())))


# --------------------------------------------------------------------------- Table 1
def test_table1_values_paper_columns_and_ratios(tmp_path):
    values = synthetic_sweep(tmp_path / "runs")
    out = tmp_path / "reports"
    assert cli.main([str(tmp_path / "runs"), "--out", str(out), "--no-figures"]) == 0
    rows = _csv(out / "table1.csv")
    assert len(rows) == 6
    pair = {"Type-1": ("type1", "baseline"), "Type-2": ("it2", "iait2f")}
    for row in rows:
        case, side = int(row["case"]), row["controller"]
        e, u = values[(case,) + pair[side]]
        ours = {"IAE_1": abs(e[0]) * H, "IAE_2": abs(e[1]) * H, "IAU_1": abs(u[0]) * H, "IAU_2": abs(u[1]) * H}
        for j, col in enumerate(("IAE_1", "IAE_2", "IAU_1", "IAU_2")):
            paper = PAPER[(case, side)][j]
            assert row[col] == f"{ours[col]:.3f}"
            assert row[f"{col}_paper"] == paper
            assert row[f"{col}_ratio"] == f"{ours[col] / float(paper):.2f}"
        assert (row["runs_ok"], row["runs_total"]) == ("1", "1")
    md = (out / "table1.md").read_text()
    tex = (out / "table1.tex").read_text()
    e, u = values[(3, "it2", "iait2f")]
    for text in (md, tex):
        assert f"{abs(e[1]) * H:.3f}" in text and "1.99" in text and "62.0" in text
    assert "\\begin{tabular}" in tex and "\\bottomrule" in tex
    rows = md_rows(md)
    assert rows[0][:3] == ["Case", "Controller", "Runs ok"] and [r[:2] for r in rows[2:]] == [
        [str(c), side] for c in (1, 2, 3) for side in ("Type-1", "Type-2")]


def test_table1_shows_paper_rows_without_traces_and_mean_reading(tmp_path):
    write_traces(tmp_path / "a/traces.h5", name="case1", approximator="it2", controller="iait2f",
                 e=[0.1, 0.2], u=[3.0, 4.0], metric="mean")
    out = tmp_path / "r"
    assert cli.main([str(tmp_path / "a"), "--out", str(out), "--no-figures"]) == 0
    rows = {(r["case"], r["controller"]): r for r in _csv(out / "table1.csv")}
    assert rows[("1", "Type-2")]["IAE_1"] == "0.100"     # the time mean |e| = 0.1
    assert rows[("1", "Type-2")]["IAU_2"] == "4.000"
    assert rows[("2", "Type-1")]["IAE_1"] == "" and rows[("2", "Type-1")]["IAE_1_paper"] == "0.22"
    assert "`mean` reading" in (out / "table1.md").read_text()


def test_diverged_runs_left_out_of_the_mean_and_counted(tmp_path):
    write_traces(tmp_path / "a/traces.h5", name="case1", approximator="type1", controller="baseline",
                 e=[0.1, 0.2], u=[3.0, 4.0], seeds=(0, 1), status=["ok", "diverged"])
    out = tmp_path / "r"
    assert cli.main([str(tmp_path / "a"), "--out", str(out), "--no-figures"]) == 0
    row = next(r for r in _csv(out / "table1.csv") if r["case"] == "1" and r["controller"] == "Type-1")
    assert (row["runs_ok"], row["runs_total"], row["IAE_1"]) == ("1", "2", f"{0.1 * H:.3f}")
    assert "1/2 runs diverged" in (out / "REPRODUCTION.md").read_text()


def test_table_2x2_has_all_four_cells_per_case(tmp_path):
    values = synthetic_sweep(tmp_path / "runs")
    out = tmp_path / "reports"
    assert cli.main([str(tmp_path / "runs"), "--out", str(out), "--no-figures"]) == 0
    rows = _csv(out / "table_2x2.csv")
    assert len(rows) == 12
    for row in rows:
        e, u = values[(int(row["case"][-1]), row["approximator"], row["controller"])]
        assert row["IAE_2"] == f"{abs(e[1]) * H:.3f}"
        assert row["IAU_1"] == f"{abs(u[0]) * H:.3f}"
        assert row["RMSE_1"] == f"{abs(e[0]):.3f}"
    md = (out / "table_2x2.md").read_text()
    assert all(f"### case{c}" in md for c in (1, 2, 3))


# --------------------------------------------------------------------------- figures
FIG_STEMS = {1: ["fig06_case1_outputs", "fig07_case1_errors", "fig08_case1_control"],
             2: ["fig09_case2_outputs", "fig10_case2_errors", "fig11_case2_control"],
             3: ["fig12_case3_outputs", "fig13_case3_errors", "fig14_case3_control"]}


def _publish(out, files):
    with Output(dirs=[out]) as output:
        output.publish(files)


def _assert_written(out, stems):
    """Each figure is a PNG and a PDF (by their magic bytes), with no temporary file left."""
    for stem in stems:
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", stem
        assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-", stem
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp") or p.name.startswith(".it2exp-report.stage")]


def _line(ax, label):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return np.asarray(line.get_xdata()), np.asarray(line.get_ydata())


PAIR_LABEL = {"type-1": "type-1 [24] (type1 + baseline)", "type-2": "type-2 IAIT2F (it2 + iait2f)"}
PAIR_CELL = {"type-1": ("type1", "baseline"), "type-2": ("it2", "iait2f")}


def test_every_figure_draws_the_traces_with_names_and_units_m2(tmp_path):
    """Figs. 6-14: the lines are the synthetic traces (y = sin t + e, e, u constant, written
    above), on axes labelled with the file's names and units; Fig. 1 and the page's links."""
    values = synthetic_sweep(tmp_path / "runs", m=2)
    out = tmp_path / "reports"
    result = reproduce.run([tmp_path / "runs"], out, tmp_path / "ERRATA.md", backlash_fn=_backlash())
    _assert_written(out, ["fig01_hysteresis"] + sum(FIG_STEMS.values(), []))
    figs = {f["number"]: f for f in result["figures"]}
    assert list(figs) == [1] + list(range(6, 15))
    t = np.linspace(0.0, H, int(round(H / DT)) + 1)
    for case in (1, 2, 3):
        outputs, errors, control = (figs[n]["figure"] for n in range(6 + 3 * (case - 1), 9 + 3 * (case - 1)))
        for i in range(2):
            ax_y, ax_e, ax_u = outputs.axes[i], errors.axes[i], control.axes[i]
            np.testing.assert_allclose(_line(ax_y, "reference")[1], np.sin(t), rtol=0, atol=1e-15)
            for side, label in PAIR_LABEL.items():
                e, u = values[(case, *PAIR_CELL[side])]
                x, y = _line(ax_y, label)
                np.testing.assert_array_equal(x, t)
                np.testing.assert_allclose(y, np.sin(t) + e[i], rtol=0, atol=1e-12)
                np.testing.assert_allclose(_line(ax_e, label)[1], e[i], rtol=0, atol=1e-12)
                np.testing.assert_array_equal(_line(ax_u, label)[1], np.full(t.size, u[i]))
            assert ax_y.get_ylabel() == f"q{i + 1} [rad]"
            assert ax_e.get_ylabel() == f"e{i + 1} = q{i + 1} - ref [rad]"
            assert ax_u.get_ylabel() == f"tau{i + 1} [N m]"
            assert not ax_y.collections  # one run per cell: no band
        assert outputs.axes[1].get_xlabel() == "t [s]"
    text = (out / "REPRODUCTION.md").read_text()
    assert "(fig06_case1_outputs.png)" in text and "(fig14_case3_control.png)" in text
    assert "make reproduce" in text and "](../ERRATA.md)" in text


@pytest.mark.parametrize("m", [1, 3])
def test_figures_for_other_numbers_of_outputs(tmp_path, m):
    for approx, ctrl in (("it2", "iait2f"), ("type1", "baseline")):
        write_traces(tmp_path / "runs" / approx / "traces.h5", name="case1", approximator=approx,
                     controller=ctrl, e=[0.1 * (i + 1) for i in range(m)], u=[1.0 + i for i in range(m)])
    out = tmp_path / "reports"
    files = {}
    figs = figures.pair_figures(load([tmp_path / "runs"]), out, files)
    _publish(out, files)
    assert [f["number"] for f in figs] == [6, 7, 8]
    _assert_written(out, FIG_STEMS[1])


def test_figures_with_one_side_only_and_several_seeds(tmp_path):
    write_traces(tmp_path / "a/traces.h5", name="case2", approximator="it2", controller="iait2f",
                 e=[0.1, 0.2], u=[3.0, 4.0], seeds=(0, 1, 2), offsets=[0.0, 0.05, 0.0])  # a range band
    out = tmp_path / "r"
    frame = load([tmp_path / "a"])
    side = figures._side(frame, cell_runs(frame, 2, ("it2", "iait2f")))
    assert figures._envelope(side, "errors", 0)[2][0] == pytest.approx(0.15)
    files = {}
    figs = figures.pair_figures(frame, out, files)
    _publish(out, files)
    assert [f["number"] for f in figs] == [9, 10, 11]
    _assert_written(out, FIG_STEMS[2])
    assert not (out / "fig06_case1_outputs.png").exists()


def test_fig1_skipped_with_a_note_without_a_backlash_operator(tmp_path, monkeypatch):
    monkeypatch.setattr(figures, "_default_backlash", lambda: None)
    write_traces(tmp_path / "a/traces.h5", name="other", approximator="it2", controller="baseline",
                 e=[0.1], u=[1.0])
    out = tmp_path / "r"
    result = reproduce.run([tmp_path / "a"], out, tmp_path / "ERRATA.md")
    assert result["figures"] == [] and not (out / "fig01_hysteresis.png").exists()
    assert "Fig. 1 not drawn" in (out / "REPRODUCTION.md").read_text()
    rows = _csv(out / "table_2x2.csv")  # a non-paper case still gets its 2x2 rows
    assert [(r["case"], r["approximator"], r["controller"], r["IAE_1"]) for r in rows if r["runs_ok"]] == \
        [("other", "it2", "baseline", f"{0.1 * H:.3f}")]


# --------------------------------------------------------------------------- determinism, CLI
def test_rerun_gives_byte_identical_tables(tmp_path):
    synthetic_sweep(tmp_path / "runs")
    out = tmp_path / "reports"
    names = ["table1.md", "table1.csv", "table1.tex", "table_2x2.md", "table_2x2.csv",
             "claims.md", "claims.json", "REPRODUCTION.md"]
    assert cli.main([str(tmp_path / "runs"), "--out", str(out), "--no-figures"]) == 0
    first = {n: (out / n).read_bytes() for n in names}
    assert cli.main([str(tmp_path / "runs"), "--out", str(out), "--no-figures"]) == 0
    assert {n: (out / n).read_bytes() for n in names} == first


def test_cli_no_traces_exits_nonzero_with_one_line(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "traces.h5.tmp").write_bytes(b"partial")  # a half-written file is not a trace
    assert cli.main([str(empty), "--out", str(tmp_path / "r")]) != 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no traces.h5 found" in err and str(empty) in err
    assert not (tmp_path / "r").exists()


def test_cli_console_entry_no_traces(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "it2exp.report.cli", str(tmp_path), "--out",
                           str(tmp_path / "r")], capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert proc.stderr.strip().count("\n") == 0 and proc.stderr.startswith("it2exp-report: error:")


def test_two_files_for_one_cell_is_an_error(tmp_path, capsys):
    for d in ("a", "b"):
        write_traces(tmp_path / d / "traces.h5", name="case1", approximator="it2", controller="iait2f",
                     e=[0.1, 0.2], u=[3.0, 4.0])
    assert cli.main([str(tmp_path), "--out", str(tmp_path / "r")]) == 2
    assert "same cell case1/it2/iait2f" in capsys.readouterr().err


def test_unreadable_file_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "traces.h5").write_bytes(b"not hdf5")
    assert cli.main([str(tmp_path / "x"), "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_stored_iae_that_disagrees_with_the_trace_is_refused(tmp_path, capsys):
    """A writer whose IAE (5, 5) is not the integral of its traces (0.2, 0.4), in a file that
    records dt as it2exp-run does: the loader recomputes every metric and refuses the file."""
    path = write_traces(tmp_path / "a/traces.h5", name="case1", approximator="it2", controller="iait2f",
                        e=[0.1, 0.2], u=[3.0, 4.0], iae=[5.0, 5.0])
    with h5py.File(path, "a") as f:
        f.attrs["dt"] = DT
    assert cli.main([str(tmp_path / "a"), "--out", str(tmp_path / "r"), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "IAE is [5.0, 5.0]" in err and not (tmp_path / "r").exists()


@pytest.mark.parametrize("edit", ["IAE", "status", "seed", "delete"])
def test_a_file_edited_after_the_run_is_refused(tmp_path, capsys, edit):
    """27.9: an IAE, status or seed attribute changed with h5py, or a run group deleted:
    `it2exp-report` exits 2 with one line naming the file and the run, and writes nothing."""
    path = write_traces(tmp_path / "a/traces.h5", name="case1", approximator="it2", controller="iait2f",
                        e=[0.1, 0.2], u=[3.0, 4.0], seeds=(0, 1))
    with h5py.File(path, "a") as f:
        group = f["runs/seed_000001"]
        if edit == "IAE":
            group.attrs["IAE"] = np.array([0.01, 0.01])
        elif edit == "status":
            group.attrs["status"] = "diverged"
            group.attrs["diverged_time"] = 1.0
        elif edit == "seed":
            group.attrs["seed"] = 7
        else:
            del f["runs/seed_000001"]
    assert cli.main([str(tmp_path / "a"), "--out", str(tmp_path / "r")]) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and str(path) in line and "rerun it2exp-run" in line
    assert ("seed" in line or "run seed_000001" in line) and not (tmp_path / "r").exists()
