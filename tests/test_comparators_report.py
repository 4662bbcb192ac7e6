"""The extended Table 1 page (it2exp/report/comparators.py) on synthetic cells whose
answers are known in closed form: a cell that is the reference plus a constant has that
constant as its paired difference with a zero-width interval; k of n diverged has the
Clopper–Pearson interval of the binomial tails; the page regenerates byte for byte."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from it2exp.report import comparators

SEEDS = np.arange(40)


def _cell(root, case, cell, iae, iau, diverged=()):
    rows = []
    for seed in SEEDS:
        ok = seed not in diverged
        value = (lambda v: v if ok else np.nan)
        rows.append({"run_id": f"seed_{seed:06d}", "seed": seed, "status": "ok" if ok else "diverged",
                     "IAE_1": value(iae[seed]), "IAE_2": value(1.0), "IAU_1": value(iau[seed]), "IAU_2": value(2.0)})
    path = root / case / cell
    path.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(path / "metrics.csv", index=False)


@pytest.fixture
def cells(tmp_path):
    rng = np.random.default_rng(0)
    iae, iau = rng.uniform(1, 2, SEEDS.size), rng.uniform(100, 200, SEEDS.size)
    _cell(tmp_path, "case1", "it2-iait2f", iae, iau)
    _cell(tmp_path, "case1", "none-pd", iae + 0.5, iau - 3.0)
    _cell(tmp_path, "case1", "type1-baseline", 3 * iae, 2 * iau, diverged=(1, 5, 9))
    return tmp_path, iae


def test_a_shifted_cell_has_the_shift_as_its_paired_difference(cells):
    cells, _ = cells
    table = comparators.summarise(comparators.load(cells)).set_index("controller")
    pd_row = table.loc["pd"]
    assert pd_row.dIAE == pytest.approx(0.5) and pd_row.dIAE_low == pytest.approx(0.5) and pd_row.dIAE_high == pytest.approx(0.5)
    assert pd_row.dIAU == pytest.approx(-3.0) and pd_row.dIAU_high == pytest.approx(-3.0)
    assert np.isnan(table.loc["iait2f"].dIAE)  # the reference is not paired with itself
    assert comparators.findings(comparators.summarise(comparators.load(cells)))[0].count("PD") == 0  # lower IAU, higher IAE


def test_the_diverged_share_has_the_clopper_pearson_interval(cells):
    cells, iae = cells
    row = comparators.summarise(comparators.load(cells)).set_index("controller").loc["baseline"]
    k, n = 3, SEEDS.size
    # the exact interval's ends solve the binomial tail equations at 2.5 % each
    assert stats.binom.sf(k - 1, n, row.diverged_low) == pytest.approx(0.025, rel=1e-6)
    assert stats.binom.cdf(k, n, row.diverged_high) == pytest.approx(0.025, rel=1e-6)
    assert (row.diverged, row.runs, row.paired_seeds) == (3, 40, 37)
    finished = ~np.isin(SEEDS, (1, 5, 9))
    assert row.IAE_1 == pytest.approx(np.mean(3 * iae[finished]))  # the mean over the runs that finished


def test_the_page_regenerates_byte_for_byte(cells, tmp_path):
    cells, _ = cells
    first, second = tmp_path / "a", tmp_path / "b"
    comparators.write(cells, first)
    comparators.write(cells, second)
    for name in ("README.md", "summary.csv", "comparators.png"):
        assert (first / name).read_bytes() == (second / name).read_bytes()


def test_a_directory_without_cells_is_one_line_error(tmp_path, capsys):
    assert comparators.main([str(tmp_path)]) == 2
    assert "no <case>/<approximator>-<controller>/metrics.csv" in capsys.readouterr().err
