"""The extended Table 1 page (it2exp/report/comparators.py): the summary on synthetic runs
whose answers are known in closed form (a cell that is the reference plus a constant has
that constant as its paired difference, with a zero-width interval; k of n diverged has
the Wilson score interval), the page regenerating byte for byte, and the whole stage,
it2exp-run of each controller then `it2exp-report comparators`, on tiny runs."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from it2exp.report import cli as report_cli
from it2exp.report import comparators
from it2exp.report.output import Output

from conftest import TINY, run_cli
from test_report import md_rows

SEEDS = np.arange(40)


def _runs(cell, iae, iau, diverged=()):
    case, approximator, controller = cell
    finished = ~np.isin(SEEDS, diverged)
    masked = lambda v: np.where(finished, v, np.nan)  # noqa: E731
    return pd.DataFrame({"case": case, "approximator": approximator, "controller": controller, "seed": SEEDS,
                         "status": np.where(finished, "ok", "diverged"), "IAE_1": masked(iae), "IAE_2": masked(1.0),
                         "IAU_1": masked(iau), "IAU_2": masked(2.0)})


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(0)
    iae, iau = rng.uniform(1, 2, SEEDS.size), rng.uniform(100, 200, SEEDS.size)
    frame = pd.concat([_runs(("case1", "it2", "iait2f"), iae, iau),
                       _runs(("case1", "none", "pd"), iae + 0.5, iau - 3.0),
                       _runs(("case1", "type1", "baseline"), 3 * iae, 2 * iau, diverged=(1, 5, 9))], ignore_index=True)
    frame = frame.assign(IAE=frame.IAE_1 + frame.IAE_2, IAU=frame.IAU_1 + frame.IAU_2)
    return comparators.summarise(frame).set_index("controller"), iae


def test_a_shifted_cell_has_the_shift_as_its_paired_difference(synthetic):
    table, _ = synthetic
    pd_row = table.loc["pd"]
    assert (pd_row.dIAE, pd_row.dIAE_low, pd_row.dIAE_high) == pytest.approx((0.5, 0.5, 0.5))
    assert (pd_row.dIAU, pd_row.dIAU_low, pd_row.dIAU_high) == pytest.approx((-3.0, -3.0, -3.0))
    assert np.isnan(table.loc["iait2f"].dIAE)  # the reference is not paired with itself
    text = comparators.findings(table.reset_index())[0]
    assert "Lower on both (paired 95 % intervals below 0): none" in text  # PD: higher IAE, lower IAU


def test_the_diverged_share_and_the_means_over_the_runs_that_finished(synthetic):
    table, iae = synthetic
    row = table.loc["baseline"]
    k, n, z = 3, SEEDS.size, stats.norm.ppf(0.975)
    p = k / n  # the Wilson score interval in closed form
    centre, half = (p + z**2 / (2 * n)) / (1 + z**2 / n), z / (1 + z**2 / n) * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    assert (row.diverged_low, row.diverged_high) == pytest.approx((centre - half, centre + half))
    assert (row.diverged, row.runs, row.paired_seeds) == (3, 40, 37)
    finished = ~np.isin(SEEDS, (1, 5, 9))
    assert row.IAE_1 == pytest.approx(np.mean(3 * iae[finished]))


def test_the_page_regenerates_byte_for_byte(synthetic, tmp_path):
    table, _ = synthetic
    for out in (tmp_path / "a", tmp_path / "b"):
        with Output(dirs=[out]) as output:
            output.publish(comparators.files(table.reset_index(), out))
    for name in ("README.md", "summary.csv", "comparators.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


@pytest.mark.slow
def test_every_controller_runs_and_reaches_the_page(tmp_path):
    """it2exp-run of the reference and of each comparator into the layout of `make
    comparators`, then `it2exp-report comparators` over them (and the paper's report, which
    names the comparator cells without a row of Table 1)."""
    options = [("it2", "iait2f"), ("type1", "baseline_projected"), ("none", "pd"), ("none", "computed_torque"),
               ("none", "slotine_li"), ("none", "sliding_mode")]
    for approximator, controller in options:
        extra = [f"approximator={approximator}"] if approximator != "none" else []
        proc = run_cli(*TINY, "experiment=case1", f"controller={controller}", *extra, "seeds=3",
                       f"hydra.run.dir={tmp_path / 'mc' / 'case1' / f'{approximator}-{controller}'}")
        assert proc.returncode == 0, proc.stderr
    assert report_cli.main(["comparators", str(tmp_path / "mc"), "--out", str(tmp_path / "page"), "--no-figures"]) == 0
    table = pd.read_csv(tmp_path / "page" / "summary.csv")
    assert sorted(table.controller) == sorted(c for _, c in options)
    assert (table.runs == 3).all() and table[table.controller != "iait2f"].dIAE.notna().all()


@pytest.mark.slow
def test_a_comparator_runs_through_an_ablation_sweep_and_its_page(tmp_path):
    """The ablation stage takes a comparator as it takes the fuzzy cells: the dt sweep of
    conf/experiment/ablation_dt.yaml with controller=pd (approximator=none replaces the
    sweep's approximators), then `it2exp-report ablation dt`."""
    sweep = tmp_path / "dt"
    proc = run_cli("-m", "experiment=ablation_dt", "controller=pd", "approximator=none", "sim.horizon=0.4",
                   "n_jobs=1", f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr
    assert report_cli.main(["ablation", "dt", "--dir", str(sweep), "--out", str(tmp_path / "page"), "--no-figures"]) == 0
    page = (tmp_path / "page" / "dt.md").read_text()
    values = [r for r in md_rows(page) if r[1:3] == ["none+pd", "1/1"]]  # the Values table: setting, cell, ok runs
    assert sorted(float(r[0].split()[0]) for r in values) == [0.0025, 0.005, 0.01, 0.02, 0.04]  # each dt, finished


def test_a_controller_of_the_users_gets_a_row_without_a_list_to_edit():
    """A kind no built-in plug-in has (a user's controller) is summarised, named by its kind
    and ordered after the built-in ones; the built-in ones by their plug-in's label."""
    rng = np.random.default_rng(1)
    iae, iau = rng.uniform(1, 2, SEEDS.size), rng.uniform(100, 200, SEEDS.size)
    frame = pd.concat([_runs(("case1", "it2", "iait2f"), iae, iau),
                       _runs(("case1", "none", "pd_feedforward"), iae + 0.25, iau + 1.0),
                       _runs(("case1", "none", "pd"), iae + 0.5, iau - 3.0)], ignore_index=True)
    frame = frame.assign(IAE=frame.IAE_1 + frame.IAE_2, IAU=frame.IAU_1 + frame.IAU_2)
    table = comparators.summarise(frame)  # in the table's order
    assert list(table.controller) == ["iait2f", "pd", "pd_feedforward"]
    assert table.set_index("controller").loc["pd_feedforward"].dIAE == pytest.approx(0.25)
    assert [comparators.label(k) for k in table.controller] == ["IAIT2F (40)–(47)", "PD (K_C gains)", "pd_feedforward"]
