"""Monte Carlo study: the randomness groups, per-seed pairing across cells, the report page
(from synthetic traces with known answers), `make montecarlo` run at 2 seeds of 0.2 s, and
the same sweep split into seed batches on the submitit_local launcher."""
from __future__ import annotations

import csv
import math
import subprocess
import sys

import h5py
import numpy as np
import pandas as pd
import pytest
import yaml

from it2exp import traces
from it2exp.compose import compose
from it2exp.report import ReportError
from it2exp.report import cli as report_cli
from it2exp.report import montecarlo as mc

from conftest import CLI, REPO

sys.path.insert(0, str(REPO / "benchmarks"))
import measure  # noqa: E402  (benchmarks/measure.py, not a package)


# --------------------------------------------------------------------------- config groups
def test_groups_default_to_none_and_set_their_keys():
    base = compose(["experiment=case3"])
    assert base.disturbance.noise_std == 0.0 and dict(base.plant.uncertainty) == {} and base.plant.x0_noise_std == 0.0
    cfg = compose(["experiment=case3", "noise=small", "uncertainty=param10", "perturbation=small"])
    assert cfg.disturbance.noise_std > 0 and cfg.plant.x0_noise_std > 0
    assert set(cfg.plant.uncertainty) == {"me", "Ie", "lce", "delta_e"}
    assert all(v == pytest.approx(0.1) for v in cfg.plant.uncertainty.values())


def test_montecarlo_experiment_on_top_of_a_case_keeps_the_case():
    cfg = compose(["experiment=[case3,montecarlo]"])
    assert cfg.name == "case3" and cfg.hysteresis.enabled and cfg.delay.kind == "sinusoidal"
    assert cfg.seeds == 200 and cfg.disturbance.kind != "none" and cfg.disturbance.amplitude > 0
    assert cfg.disturbance.noise_std > 0 and cfg.plant.uncertainty and cfg.plant.x0_noise_std > 0
    alone = compose(["experiment=montecarlo"])
    assert alone.delay.kind == "none" and not alone.hysteresis.enabled  # case 1's plant


def test_a_seed_draws_the_same_randomness_in_every_cell():
    """Pairing: seed s gives every cell the same plant draw, x(0), disturbance and noise."""
    from it2exp.experiment import draw_scenario, design

    drawn = []
    for approx, ctrl in (("type1", "baseline"), ("it2", "iait2f")):
        cfg = compose(["experiment=[case3,montecarlo]", f"approximator={approx}", f"controller={ctrl}",
                       "sim.horizon=0.1"])
        scenario, x0, _, plant = draw_scenario(cfg, design(cfg), [3, 4])
        drawn.append((x0, scenario.noise, scenario.disturbance(0.37), plant.params["me"]))
    for a, b in zip(*drawn):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    x0, noise, dist, me = drawn[0]
    assert not np.array_equal(x0[0], x0[1]) and not np.array_equal(noise[:, 0], noise[:, 1])
    assert np.all(np.abs(np.asarray(me) / 2.0 - 1.0) <= 0.1) and np.ptp(me) > 0


# --------------------------------------------------------------------------- report page
def _write_cell(path, case, approx, ctrl, seeds, iae, iau, status=None, extra=None):
    config = {"name": case, "approximator": {"kind": approx}, "controller": {"kind": ctrl},
              "sim": {"horizon": 1.0, "dt": 0.5, "method": "rk4"},
              "disturbance": {"kind": "bandlimited", "amplitude": 0.1, "bandwidth": 5.0, "noise_std": 0.001},
              "plant": {"uncertainty": {"me": 0.1}, "x0_noise_std": 0.05}, **(extra or {})}
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.array([0.0, 0.5, 1.0])
    with h5py.File(path, "w") as h5:
        traces.write_meta(h5, config=yaml.safe_dump(config), config_hash=traces.config_hash(config),
                          seeds=list(seeds))
        for k, seed in enumerate(seeds):
            st = "ok" if status is None else status[k]
            traces.write_run(h5, {"seed": seed, "status": st, "diverged_time": np.nan if st == "ok" else 0.5,
                                  "datasets": {"t": t, "y": np.zeros((3, 2)), "y_ref": np.zeros((3, 2)), "u": np.zeros((3, 2))},
                                  "metrics": {"IAE": iae[k] if st == "ok" else [np.nan] * 2,
                                              "IAU": iau[k] if st == "ok" else [np.nan] * 2}})


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """Case 1, 4 cells x 40 seeds. it2+iait2f = type1+baseline - 0.1 on IAE_1 exactly;
    type1+baseline is written in two seed batches (a split cluster sweep)."""
    root = tmp_path_factory.mktemp("mc")
    rng = np.random.default_rng(1)
    n = 40
    seeds = list(range(n))
    base_iae = 1.0 + rng.random((n, 2))
    base_iau = 50.0 + 10 * rng.random((n, 2))
    it2_iae = base_iae.copy()
    it2_iae[:, 0] -= 0.1
    _write_cell(root / "case1/type1-baseline/job0/traces.h5", "case1", "type1", "baseline", seeds[:25],
                base_iae[:25], base_iau[:25])
    _write_cell(root / "case1/type1-baseline/job1/traces.h5", "case1", "type1", "baseline", seeds[25:],
                base_iae[25:], base_iau[25:])
    _write_cell(root / "case1/it2-iait2f/traces.h5", "case1", "it2", "iait2f", seeds, it2_iae, base_iau * 1.5)
    status = ["ok"] * n
    status[7] = "diverged"
    _write_cell(root / "case1/it2-baseline/traces.h5", "case1", "it2", "baseline", seeds, base_iae, base_iau, status)
    _write_cell(root / "case1/type1-iait2f/traces.h5", "case1", "type1", "iait2f", seeds, base_iae, base_iau)
    (root / "resources.json").write_text('[{"started": "x", "command": "make montecarlo", "returncode": 0, '
                                         '"wall_s": 123.4, "peak_rss_tree_mib": 456.0, "max_rss_single_mib": 300.0, '
                                         '"interval_s": 0.25, "cpus": 2, "runs_before": 0, "runs_after": 160}]')
    out = root / "report"
    assert report_cli.main(["montecarlo", str(root), "--out", str(out)]) == 0
    return root, out, base_iae, base_iau


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_report_paired_difference_and_wins_are_the_known_answer(synthetic):
    root, out, base_iae, base_iau = synthetic
    rows = {(r["comparison"], r["metric"]): r for r in _rows(out / "paired.csv")}
    r = rows[("paper_pair", "IAE_1")]
    assert int(r["n"]) == 40 and float(r["wins"]) == 1.0
    assert float(r["diff"]) == pytest.approx(-0.1) and float(r["diff_low"]) == pytest.approx(-0.1)
    assert float(r["diff_high"]) == pytest.approx(-0.1)
    r = rows[("paper_pair", "IAU_2")]
    assert float(r["ratio"]) == pytest.approx(1.5) and float(r["wins"]) == 0.0
    r = rows[("approximator@baseline", "IAE_1")]  # one seed diverged on the it2+baseline side
    assert int(r["n"]) == 39 and int(r["n_dropped"]) == 1 and float(r["diff"]) == pytest.approx(0.0)


def test_report_summary_merges_seed_batches_and_counts_divergence(synthetic):
    root, out, base_iae, _ = synthetic
    rows = {(r["approximator"], r["controller"], r["metric"]): r for r in _rows(out / "summary.csv")}
    r = rows[("type1", "baseline", "IAE_1")]
    assert int(r["n"]) == 40 and float(r["mean"]) == pytest.approx(base_iae[:, 0].mean())
    assert float(r["std"]) == pytest.approx(base_iae[:, 0].std(ddof=1))
    assert float(r["ci_low"]) < float(r["mean"]) < float(r["ci_high"])
    r = rows[("it2", "baseline", "IAE_1")]
    assert int(r["diverged"]) == 1 and int(r["n"]) == 39
    page = (out / "README.md").read_text()
    for text in ("wall time **123 s**", "peak memory **456 MiB**", "## Headline", "b wins", "95 % CI",
                 "B = 2000", "job0/traces.h5", "job1/traces.h5", "boxes.png", "paired.png"):
        assert text in page, text
    assert (out / "boxes.png").stat().st_size > 10_000 and (out / "paired.png").stat().st_size > 10_000


def test_the_figures_draw_each_cells_values_and_each_pairs_ratio_seed_by_seed(synthetic, monkeypatch):
    """What the two figures hand to matplotlib's boxplot, against the fixture's known arrays: each
    cell's values (a diverged run not drawn) and, per comparison, b / a seed by seed; a comparison
    whose cell is absent gets no row of panels."""
    root, _, base_iae, base_iau = synthetic
    drawn, draw = [], mc._boxes

    def recorded(ax, data, labels, *args, **kwargs):
        drawn.append((labels, data))
        return draw(ax, data, labels, *args, **kwargs)
    monkeypatch.setattr(mc, "_boxes", recorded)
    frame = mc.load([root])
    mc.boxes_figure(frame)
    labels, data = drawn[0]  # case1, IAE_1
    assert labels == ["type1\nbaseline", "type1\niait2f", "it2\nbaseline", "it2\niait2f"]
    np.testing.assert_array_equal(data[0], base_iae[:, 0])
    np.testing.assert_array_equal(data[1], base_iae[:, 0])
    np.testing.assert_array_equal(data[2], np.delete(base_iae[:, 0], 7))  # it2+baseline's seed 7 diverged
    np.testing.assert_array_equal(data[3], base_iae[:, 0] - 0.1)
    drawn.clear()
    mc.paired_figure(frame)
    assert len(drawn) == len(mc.COMPARISONS)  # one case with all four cells: every comparison
    metrics, ratios = drawn[0]  # the paper's pair: it2+iait2f / type1+baseline
    assert metrics == ["IAE_1", "IAE_2", "IAU_1", "IAU_2"]
    np.testing.assert_array_equal(ratios[0], (base_iae[:, 0] - 0.1) / base_iae[:, 0])
    np.testing.assert_allclose(ratios[2], np.full(40, 1.5), rtol=1e-15)
    _, ratios = drawn[2]  # approximator@baseline: it2+baseline / type1+baseline, the same values
    np.testing.assert_array_equal(ratios[0], np.ones(39))
    drawn.clear()
    fig = mc.paired_figure(mc.load([root / "case1/type1-baseline", root / "case1/it2-iait2f"]))
    assert [labels for labels, _ in drawn] == [metrics] and len(fig.axes) == 1  # the paper's pair alone


def test_the_paired_figure_leaves_blank_the_panel_of_a_cell_absent_in_one_case(tmp_path):
    """Two cases, it2+baseline run in case2 only: the figure's rows are the paper's pair and the two
    comparisons with it2+baseline (approximator@baseline, controller@it2), whose case1 panels are blank."""
    seeds, values = [0, 1, 2], np.ones((3, 2))
    for case, cells in (("case1", ("type1-baseline", "it2-iait2f")),
                        ("case2", ("type1-baseline", "it2-iait2f", "it2-baseline"))):
        for cell in cells:
            _write_cell(tmp_path / case / cell / "traces.h5", case, *cell.split("-"), seeds, values, 50 * values)
    fig = mc.paired_figure(mc.load([tmp_path]))
    assert [ax.axison for ax in fig.axes] == [True, True, False, True, False, True]  # rows x (case1, case2)


def test_two_cells_are_paired_by_seed_whatever_their_order_and_a_diverged_run_is_missing():
    """frame.paired_runs on two hand-built cells: b lacks a's seed 1 and lists its seeds in another
    order; a's seed 3 diverged, with a finite value left in its row. The pairs are seeds 0, 2, 3."""
    from it2exp.report.frame import paired_runs

    a = pd.DataFrame({"seed": [0, 1, 2, 3], "status": ["ok", "ok", "ok", "diverged"], "IAE_1": [1.0, 2.0, 3.0, 4.0]})
    b = pd.DataFrame({"seed": [3, 0, 2], "status": ["ok"] * 3, "IAE_1": [30.0, 10.0, 20.0]})
    a, b = paired_runs(a, b, ["IAE_1"])
    assert list(a.index) == list(b.index) == [0, 2, 3]
    np.testing.assert_array_equal((b["IAE_1"] / a["IAE_1"]).to_numpy(), [10.0, 20.0 / 3.0, np.nan])


def test_report_is_deterministic(synthetic, tmp_path):
    root, out, _, _ = synthetic
    again = tmp_path / "again"
    assert report_cli.main(["montecarlo", str(root), "--out", str(again), "--no-figures"]) == 0
    for name in ("summary.csv", "paired.csv"):
        assert (again / name).read_bytes() == (out / name).read_bytes()


def test_report_refuses_one_cell_with_two_configs(synthetic, tmp_path):
    root, _, base_iae, base_iau = synthetic
    _write_cell(tmp_path / "a/traces.h5", "case1", "it2", "iait2f", [0], base_iae[:1], base_iau[:1])
    _write_cell(tmp_path / "b/traces.h5", "case1", "it2", "iait2f", [1], base_iae[:1], base_iau[:1],
                extra={"seeds": 1, "errata": {"metric": "mean"}})
    with pytest.raises(ReportError, match="different configs"):
        mc.load([tmp_path])
    _write_cell(tmp_path / "b/traces.h5", "case1", "it2", "iait2f", [0], base_iae[:1], base_iau[:1])
    with pytest.raises(ReportError, match="same cell case1/it2/iait2f"):
        mc.load([tmp_path])


# Two processes of 30 MiB each (a child holding 30 MiB and its own child holding 30 MiB),
# both waiting for the file named by argv[1] before they exit.
TWO_HOLDERS = """
import os, subprocess, sys, time
held = bytearray(30 * 2**20)
if len(sys.argv) < 3:
    child = subprocess.Popen([sys.executable, "-c", __doc__, sys.argv[1], "child"])
while not os.path.exists(sys.argv[1]):
    time.sleep(0.01)
if len(sys.argv) < 3:
    child.wait()
"""


def test_measure_logs_wall_time_and_memory(tmp_path, monkeypatch):
    """`benchmarks/measure.py --log res.json -- python -c TWO_HOLDERS release`: the sampler
    sums the tree, 60 MiB over two processes of 30 MiB. The processes hold their memory
    until the sampler has seen both (the test releases them from the sampler itself, so
    the release file exists only if a sample summed them), whatever the load. (getrusage's
    maximum, the other figure of the record, covers every child this test process ever
    had, so it cannot tell the tree from one process here.)"""
    release = tmp_path / "release"
    sample = measure._tree_rss

    def sample_then_release(proc):
        rss = sample(proc)
        if rss >= 60 * 2**20:
            release.touch()
        return rss

    monkeypatch.setattr(measure, "_tree_rss", sample_then_release)
    log = tmp_path / "res.json"
    script = f"__doc__ = {TWO_HOLDERS!r}\n" + TWO_HOLDERS
    rc = measure.main(["--log", str(log), "--interval", "0.05", "--", sys.executable, "-c", script, str(release)])
    assert rc == 0 and release.exists()
    rec = yaml.safe_load(log.read_text())[-1]
    assert rec["returncode"] == 0 and rec["wall_s"] > 0
    assert rec["peak_rss_tree_mib"] >= 60 and rec["max_rss_single_mib"] >= 30


# --------------------------------------------------------------------------- make / launchers
CELLS = [(case, approximator, controller) for case in ("case1", "case2", "case3")
         for approximator in ("it2", "type1") for controller in ("iait2f", "baseline")]


@pytest.mark.slow
def test_make_montecarlo_runs_the_12_cells_then_the_page(tmp_path):
    """`make montecarlo` at 2 seeds of 0.2 s: each of the 12 cells lands in its own directory
    with the config of `experiment=[<case>,montecarlo]` for its pair (every random source on,
    the case kept), the measured resources count the 24 runs, and the page covers the 12 cells.
    Catches a cell missing from the sweep, a cell in the wrong directory, the montecarlo
    group not applied (or applied over the case), and the page not drawn from MC_DIR."""
    runs, page = tmp_path / "runs", tmp_path / "page"
    proc = subprocess.run(["make", "-o", ".venv/.installed", "montecarlo", f"PY={sys.executable}", f"RUN={CLI}",
                           f"REPORT={CLI.with_name('it2exp-report')}", f"MC_DIR={runs}", f"MC_OUT={page}",
                           "MC_SEEDS=2", "MC_ARGS=sim.horizon=0.2 n_jobs=1"],
                          cwd=REPO, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.parent.relative_to(runs).as_posix() for p in runs.rglob("traces.h5")) == sorted(
        f"{case}/{approximator}-{controller}" for case, approximator, controller in CELLS)
    for case, approximator, controller in CELLS:
        path = runs / case / f"{approximator}-{controller}" / "traces.h5"
        with h5py.File(path, "r") as h5:
            stored = yaml.safe_load(h5.attrs["config"])
        assert traces.completed_seeds(path) == [0, 1]
        expected = compose([f"experiment=[{case},montecarlo]", f"approximator={approximator}",
                            f"controller={controller}", "sim.horizon=0.2"])
        assert stored["name"] == case and traces.config_hash(stored) == traces.config_hash(expected)
        assert stored["disturbance"]["kind"] == "bandlimited" and stored["plant"]["uncertainty"]
    resources = yaml.safe_load((runs / "resources.json").read_text())[-1]
    assert (resources["returncode"], resources["runs_before"], resources["runs_after"]) == (0, 0, 24)
    summary = pd.read_csv(page / "summary.csv")
    assert sorted(set(summary[["case", "approximator", "controller"]].itertuples(index=False, name=None))) == sorted(CELLS)
    assert (summary["runs"] == 2).all()


@pytest.mark.slow
def test_submitit_local_seed_batches_merge_into_one_cell(cli, tmp_path):
    """The cluster recipe on this machine: one cell's seeds split over two submitit jobs,
    each in its own directory; the report merges them into one cell of 4 seeds (a seed's
    result does not depend on its batch: tests/test_pipeline.py)."""
    sweep = tmp_path / "mc"
    common = ["experiment=[case3,montecarlo]", "approximator=it2", "controller=iait2f", "sim.horizon=0.1",
              "n_jobs=1"]
    proc = cli("-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10", *common,
               "seeds=[0,1],[2,3]", f"hydra.sweep.dir={sweep}",
               "hydra.sweep.subdir=${name}/${approximator.kind}-${controller.kind}/job${hydra.job.num}")
    assert proc.returncode == 0, proc.stderr
    assert len(list(sweep.rglob("traces.h5"))) == 2 and (sweep / ".submitit").is_dir()
    frame = mc.load([sweep])
    assert frame.groupby(["case", "approximator", "controller"]).ngroups == 1
    assert frame[["case", "approximator", "controller"]].iloc[0].tolist() == ["case3", "it2", "iait2f"]
    assert frame["seed"].tolist() == [0, 1, 2, 3] and frame["path"].nunique() == 2
    assert np.all(np.isfinite(frame["IAE_1"]))
    assert not math.isnan(mc.summary_rows(frame, B=200)[0]["mean"])
