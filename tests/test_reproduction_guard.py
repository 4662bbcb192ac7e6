"""CI guard: the committed replicas and claim verdicts of `make reproduce` hold on any machine.

`make reproduce` runs the 12 cells (3 cases x approximator x controller) as replicas, seeds
whose x(0) moves by 1e-12 (`perturbation=replicas`), and the report writes their statistics
to reports/replicas.csv (it2exp/report/replicas.py); it2exp/report/guard.py checks fresh
replicas against them (stable cells tightly, erratic cells by distribution).

Here:
  (a) the guard passes on fresh replicas with another 1e-12 draw of x(0) (other seeds);
  (b) a 1 % change of gamma1, of K_O, or of the IT2 footprint delta fails it on the stable cells;
  (c) the guard's logic, the classification and the tables on a small fake reproduce
      directory with chosen metrics (no simulation);
  and, with the constants below set to the committed run, the fresh replicas against the
  committed reports/replicas.csv and reports/claims.json.

The simulations take their horizon and number of replicas from the constants below.
"""
import csv
import io
import json
import multiprocessing
import subprocess
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import h5py
import numpy as np
import pytest
from omegaconf import OmegaConf

from it2exp.compose import compose
from it2exp.experiment import batch_inputs, describe, design, run_batch
from it2exp.report import cli, figures, reproduce
from it2exp.report.frame import load
from it2exp.report.frame import cell_runs
from it2exp.report.output import Output
from it2exp.report import claims as claims_mod
from it2exp.report import replicas as replicas_mod
from it2exp.report.guard import (DIVERGED_CONFIDENCE, STABLE_FACTOR, load_committed, stable_tolerance,
                                 violations)
from it2exp.traces import config_hash, write_meta, write_run

HORIZON = None     # s; None: the committed configs' horizon (what reports/ was made with)
REPLICAS = 32      # replicas per cell (make reproduce: REPRO_REPLICAS, 32)
FRESH_SEED = 1000  # a fresh set's first seed: another 1e-12 draw of x(0) than seeds 0..REPLICAS-1
WORKERS = 2
CHANGE = 1.01      # the 1 % change of the method the guard must catch

ROOT = Path(__file__).resolve().parent.parent
REPORTS = ROOT / "reports"
CELLS = [(case, a, c) for case in ("case1", "case2", "case3")
         for a in ("it2", "type1") for c in ("iait2f", "baseline")]
AT_COMMITTED = HORIZON is None
committed_only = pytest.mark.skipif(
    not AT_COMMITTED, reason="the committed reports/ are at the configs' horizon; set HORIZON = None")


def _compose(cell, change):
    case, approximator, controller = cell
    cfg = compose([f"experiment={case}", f"approximator={approximator}", f"controller={controller}",
                   "perturbation=replicas"]
                  + ([] if HORIZON is None else [f"sim.horizon={HORIZON}"]))
    if change == "gamma1":
        cfg.controller.gamma1 = CHANGE * cfg.controller.gamma1
    elif change == "K_O":
        cfg.plant.gains.K_O = [[CHANGE * float(v) for v in row] for row in cfg.plant.gains.K_O]
    elif change == "delta":
        cfg.approximator.delta = CHANGE * cfg.approximator.delta
    return cfg


def simulate_cell(job):
    cell, seeds, change = job
    cfg = _compose(cell, change)
    return OmegaConf.to_container(cfg, resolve=True), describe(cfg), run_batch(cfg, seeds)


def simulate(root: Path, first_seed: int, change=None, cells=CELLS) -> Path:
    """The cells' replicas (seeds first_seed..first_seed + REPLICAS - 1) written as `make reproduce` does."""
    seeds = list(range(first_seed, first_seed + REPLICAS))
    jobs = [(cell, seeds, change) for cell in cells]
    with ProcessPoolExecutor(WORKERS, mp_context=multiprocessing.get_context("spawn")) as pool:
        for cell, (container, meta, results) in zip(cells, pool.map(simulate_cell, jobs)):
            path = root / cell[0] / f"{cell[1]}-{cell[2]}" / "traces.h5"
            path.parent.mkdir(parents=True)
            cfg = OmegaConf.create(container)
            with h5py.File(path, "w") as h5:
                write_meta(h5, config=OmegaConf.to_yaml(cfg), config_hash=config_hash(cfg), meta=meta,
                           seeds=[r["seed"] for r in results])
                for result in results:
                    write_run(h5, result)
    return root


def replicas_of(root):
    return replicas_mod.classify_all(load([root]))


def committed_from(root, out):
    """What the report commits for the replicas under `root`, read back as the guard reads it."""
    files = {}
    replicas_mod.write_replicas(load([root]), out, files)
    with Output(dirs=[out]) as output:
        output.publish(files)
    return load_committed(out / "replicas.csv")


@pytest.fixture(scope="module")
def committed(tmp_path_factory):
    """The committed side at this module's constants: seeds 0..REPLICAS-1, through replicas.csv."""
    base = tmp_path_factory.mktemp("committed")
    return committed_from(simulate(base / "reproduce", 0), base / "out")


@pytest.fixture(scope="module")
def fresh_root(tmp_path_factory):
    return simulate(tmp_path_factory.mktemp("fresh"), FRESH_SEED)


# --------------------------------------------------------------------------- (a), (b)
@pytest.mark.slow
def test_guard_passes_on_replicas_with_another_1e12_draw_of_x0(committed, fresh_root):
    assert any(c["class"] == replicas_mod.STABLE for c in committed.values())
    assert violations(replicas_of(fresh_root), committed) == []


@pytest.mark.slow
@pytest.mark.parametrize("change", ["gamma1", "K_O", "delta"])
def test_a_one_percent_change_of_the_method_fails_the_guard_on_the_stable_cells(committed, change,
                                                                                tmp_path):
    # delta is the IT2 footprint: a type-1 approximator has delta = 0, unchanged by a factor
    stable = [cell for cell in CELLS if committed[cell]["class"] == replicas_mod.STABLE
              and (change != "delta" or cell[1] == "it2")]
    assert stable
    fresh = replicas_of(simulate(tmp_path, FRESH_SEED, change, stable))
    found = violations(fresh, {cell: committed[cell] for cell in stable})
    assert found, f"a 1 % change of {change} left every stable cell inside the guard"


# --------------------------------------------------------------------------- the committed reports/
@pytest.mark.slow
@committed_only
def test_committed_replicas_match_fresh_replicas(fresh_root):
    assert violations(replicas_of(fresh_root), load_committed(REPORTS / "replicas.csv")) == []


@pytest.mark.slow
@committed_only
def test_committed_claim_verdicts_match_fresh_replicas(fresh_root):
    fresh = {c["id"]: c["verdict"] for c in claims_mod.evaluate(load([fresh_root]))}
    committed = {c["id"]: c["verdict"] for c in json.loads((REPORTS / "claims.json").read_text())}
    assert fresh == committed


# --------------------------------------------------------------------------- (c) fake directory
T = np.linspace(0.0, 1.0, 11)


def fake_result(seed, iae, iau, status="ok"):
    """One run_batch-shaped result with the given metrics (traces are a placeholder)."""
    iae, iau = np.asarray(iae, float), np.asarray(iau, float)
    diverged = status != "ok"
    y_ref = np.stack([np.sin(T), np.cos(T)], axis=1)
    nan = np.full(2, np.nan)
    return {"seed": seed, "status": status, "diverged_time": 0.5 if diverged else np.nan,
            "datasets": {"t": T, "y": y_ref + 0.01 * (seed + 1), "y_ref": y_ref, "u": np.ones((T.size, 2)),
                         "u_applied": np.ones((T.size, 2))},
            "metrics": {"IAE": nan if diverged else iae, "IAU": nan if diverged else iau}}


def write_fake_cell(root, cell, rows):
    """rows: one (iae (2,), iau (2,), status) per replica, seeds 0, 1, ..."""
    case, approximator, controller = cell
    config = {"name": case, "approximator": {"kind": approximator}, "controller": {"kind": controller},
              "sim": {"dt": 0.1, "horizon": 1.0}, "errata": {"metric": "integral"}}
    path = Path(root) / case / f"{approximator}-{controller}" / "traces.h5"
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = OmegaConf.create(config)
    with h5py.File(path, "w") as h5:
        write_meta(h5, config=OmegaConf.to_yaml(cfg), config_hash=config_hash(cfg),
                   meta={"output_names": ["q1", "q2"], "output_units": ["rad", "rad"],
                         "input_names": ["tau1", "tau2"], "input_units": ["N m", "N m"]}, seeds=list(range(len(rows))))
        for seed, (iae, iau, status) in enumerate(rows):
            write_run(h5, fake_result(seed, iae, iau, status))


STABLE_CELL = ("case1", "it2", "iait2f")
ERRATIC_CELL = ("case1", "type1", "baseline")
DIVERGING_CELL = ("case2", "it2", "baseline")
ERRATIC_IAE_1 = list(np.linspace(10.0, 50.0, 17))  # 17 ok replicas: at least MIN_OK_FOR_BAND


def fake_reproduce(root, *, stable_scale=1.0, erratic_shift=0.0, diverging=2, stable_status="ok"):
    """A stable cell (replicas agree to 1e-7), an erratic one (IAE_1 10..50), one with diverged replicas."""
    write_fake_cell(root, STABLE_CELL, [
        (stable_scale * np.array([2.425, 1.415]) * (1 + 1e-7 * k), stable_scale * np.array([128.274, 39.848]),
         stable_status if k == 4 else "ok") for k in range(5)])
    write_fake_cell(root, ERRATIC_CELL, [
        ([v + erratic_shift, 48.0 + k / 4], [579.0 - 2.5 * k, 250.0], "ok") for k, v in enumerate(ERRATIC_IAE_1)])
    write_fake_cell(root, DIVERGING_CELL, [
        ([12.0, 31.0], [290.0, 121.0], "diverged" if k < diverging else "ok") for k in range(8)])
    return root


def test_classification_and_spread_of_a_fake_reproduction(tmp_path):
    reps = replicas_of(fake_reproduce(tmp_path / "r"))
    stable, erratic, diverging = reps[STABLE_CELL], reps[ERRATIC_CELL], reps[DIVERGING_CELL]
    assert (stable.klass, erratic.klass, diverging.klass) == ("stable", "erratic", "erratic")
    # IAE_1 of the stable cell: 2.425 (1 + 1e-7 k), k = 0..4: (max - min) / median = 4e-7 / (1 + 2e-7)
    assert stable.metrics["IAE_1"]["spread"] == pytest.approx(4e-7 / (1 + 2e-7), rel=1e-6)
    assert stable.metrics["IAU_1"]["spread"] == 0.0
    assert erratic.metrics["IAE_1"]["spread"] == pytest.approx((50 - 10) / 30)
    assert (erratic.metrics["IAE_1"]["p5"], erratic.metrics["IAE_1"]["p95"]) == pytest.approx((12.0, 48.0))
    assert (diverging.diverged, diverging.runs, diverging.diverged_share) == (2, 8, 0.25)
    # the threshold decides: above the stable cell's spread, the erratic cell is still erratic
    reps = replicas_mod.classify_all(load([tmp_path / "r"]), threshold=1e-7)
    assert reps[STABLE_CELL].klass == "erratic"


def test_guard_passes_on_the_same_replicas_and_on_an_erratic_median_inside_its_band(tmp_path):
    committed = committed_from(fake_reproduce(tmp_path / "a"), tmp_path / "out")
    assert violations(replicas_of(tmp_path / "a"), committed) == []
    shifted = replicas_of(fake_reproduce(tmp_path / "b", erratic_shift=15.0))  # median 45 in [12, 48]
    assert violations(shifted, committed) == []


def test_guard_fails_when_a_stable_median_moves_beyond_its_tolerance(tmp_path):
    committed = committed_from(fake_reproduce(tmp_path / "a"), tmp_path / "out")
    tol = stable_tolerance(committed[STABLE_CELL]["metrics"]["IAE_1"]["spread"])
    assert tol == pytest.approx(STABLE_FACTOR * 4e-7 / (1 + 2e-7) + 1e-6, rel=1e-3)  # 7 digits printed
    moved = replicas_of(fake_reproduce(tmp_path / "b", stable_scale=1.001))  # 0.1 %, every metric
    found = violations(moved, committed)
    assert len(found) == 4 and all(v.startswith("case1/it2/iait2f IA") for v in found)


def test_guard_fails_on_a_diverged_replica_of_a_stable_cell(tmp_path):
    committed = committed_from(fake_reproduce(tmp_path / "a"), tmp_path / "out")
    fresh = replicas_of(fake_reproduce(tmp_path / "b", stable_status="diverged"))
    assert violations(fresh, committed) == ["case1/it2/iait2f: 1/5 replicas diverged; the committed "
                                            "stable cell had none"]


def test_guard_fails_on_an_erratic_median_outside_its_band(tmp_path):
    committed = committed_from(fake_reproduce(tmp_path / "a"), tmp_path / "out")
    fresh = replicas_of(fake_reproduce(tmp_path / "b", erratic_shift=20.0))  # median 50 > p95 48
    found = violations(fresh, committed)
    assert len(found) == 1 and found[0].startswith("case1/type1/baseline IAE_1: fresh median 50 outside")


def test_an_erratic_cell_with_few_ok_replicas_is_guarded_by_its_divergence_share_only(tmp_path):
    """The diverging cell has 6 ok replicas of 8, fewer than MIN_OK_FOR_BAND: its medians may
    move anywhere (they estimate nothing), its share of diverged replicas may not."""
    from it2exp.report.guard import MIN_OK_FOR_BAND

    assert 8 - 2 < MIN_OK_FOR_BAND <= len(ERRATIC_IAE_1)
    committed = committed_from(fake_reproduce(tmp_path / "a"), tmp_path / "out")
    moved = tmp_path / "b"
    fake_reproduce(moved)
    write_fake_cell(moved, DIVERGING_CELL, [([120.0, 310.0], [2900.0, 1210.0], "diverged" if k < 2 else "ok")
                                            for k in range(8)])
    assert violations(replicas_of(moved), committed) == []


def test_guard_fails_on_a_divergence_share_outside_its_binomial_interval(tmp_path):
    from scipy.stats import binomtest
    committed = committed_from(fake_reproduce(tmp_path / "a"), tmp_path / "out")
    ci = binomtest(2, 8).proportion_ci(confidence_level=DIVERGED_CONFIDENCE, method="exact")
    inside = max(k for k in range(8) if k / 8 <= ci.high)
    assert violations(replicas_of(fake_reproduce(tmp_path / "b", diverging=inside)), committed) == []
    found = violations(replicas_of(fake_reproduce(tmp_path / "c", diverging=inside + 1)), committed)
    assert len(found) == 1 and "replicas diverged, outside" in found[0]


def test_guard_reports_a_cell_present_on_one_side_only(tmp_path):
    committed = committed_from(fake_reproduce(tmp_path / "a"), tmp_path / "out")
    fresh = replicas_of(tmp_path / "a")
    del fresh[ERRATIC_CELL]
    assert violations(fresh, committed) == ["case1/type1/baseline: present in only one of fresh and committed"]


def _csv(path):
    return list(csv.DictReader(io.StringIO(Path(path).read_text())))


def test_tables_print_stable_values_exactly_and_erratic_ones_as_median_and_band(tmp_path):
    fake_reproduce(tmp_path / "r")
    out = tmp_path / "reports"
    assert cli.main([str(tmp_path / "r"), "--out", str(out), "--no-figures"]) == 0
    rows = {(r["case"], r["controller"]): r for r in _csv(out / "table1.csv")}
    t2, t1 = rows[("1", "Type-2")], rows[("1", "Type-1")]
    assert (t2["class"], t2["IAE_1"], t2["IAE_1_p5"], t2["IAU_2"]) == ("stable", "2.425", "", "39.848")
    # erratic IAE_1 10..50: median 30, p5-p95 [12, 48]; a band 36 wide (2 significant digits) supports no decimal
    assert (t1["class"], t1["IAE_1"], t1["IAE_1_p5"], t1["IAE_1_p95"]) == ("erratic", "30", "12", "48")
    # IAE_2 48..52 (steps of 0.25): band [48.2, 51.8], 3.6 wide: one decimal; ratio to the paper's 0.19: 263 (no decimal:
    # a unit 0.1 of 50.0 is 0.5 of the ratio)
    assert (t1["IAE_2"], t1["IAE_2_p5"], t1["IAE_2_p95"], t1["IAE_2_ratio"]) == ("50.0", "48.2", "51.8", "263")
    # IAU_1 539..579 (steps of 2.5): band [541, 577], 36 wide: no decimal
    assert (t1["IAU_1"], t1["IAU_1_p5"], t1["IAU_1_p95"]) == ("559", "541", "577")
    md = (out / "table1.md").read_text()
    assert "| 30† [12, 48] |" in md and "erratic †" in md and "2.425 |" in md
    assert "30$^\\dagger$ [12, 48]" in (out / "table1.tex").read_text()
    two = {(r["case"], r["approximator"], r["controller"]): r for r in _csv(out / "table_2x2.csv")}
    assert two[("case2", "it2", "baseline")]["diverged_share"] == "0.25"
    assert two[("case2", "it2", "baseline")]["class"] == "erratic"
    replicas = {(r["case"], r["approximator"], r["controller"]): r for r in _csv(out / "replicas.csv")}
    assert replicas[ERRATIC_CELL]["IAE_1_median"] == "30" and replicas[ERRATIC_CELL]["class"] == "erratic"
    assert replicas[STABLE_CELL]["IAU_1_median"] == "128.2740000"  # identical replicas: 10 significant digits
    text = (out / "REPRODUCTION.md").read_text()
    assert "## Which numbers are exact: replicas" in text and "**Exact** (1 stable cells)" in text


def test_claims_state_the_statistic_they_were_decided_on(tmp_path):
    results = claims_mod.evaluate(load([fake_reproduce(tmp_path / "r")]))
    similar = next(r for r in results if r["id"] == "c1-similar")
    assert similar["statistic"] == "median over replicas of IAE (a diverged replica = inf)"
    # case 1: type-1 IAE_1 median 30 (replicas 10..50), type-2 2.425 (1 + 1e-7 k), k = 0..4
    assert similar["numbers"]["IAE type-1"][0] == 30.0
    assert similar["numbers"]["IAE type-2"][0] == pytest.approx(2.425 * (1 + 2e-7))


@pytest.mark.parametrize("value", ["0", "-1e-3", "nan", "inf", "x"])
def test_stable_threshold_must_be_positive(tmp_path, capsys, value):
    fake_reproduce(tmp_path / "r")
    assert cli.main([str(tmp_path / "r"), "--out", str(tmp_path / "o"), "--no-figures",
                     f"--stable-threshold={value}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("it2exp-report: error: stable-threshold: ")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", ["0", "-3", "abc", ""])
def test_make_refuses_fewer_than_one_replica_before_anything_runs(value):
    proc = subprocess.run(["make", "-s", "-C", str(ROOT), "check-replicas", f"REPRO_REPLICAS={value}"],
                          capture_output=True, text=True)
    assert proc.returncode != 0
    ours = [line for line in proc.stderr.splitlines() if not line.startswith("make")]
    assert ours == [f"error: seeds: REPRO_REPLICAS must be an integer >= 1, got '{value}'"]


def test_the_replicas_perturbation_moves_x0_of_every_seed_by_about_1e12():
    cfg = compose(["perturbation=replicas"])
    x0 = batch_inputs(cfg, design(cfg), [0, 1, 2])[4]
    moved = np.abs(x0 - np.asarray(cfg.plant.x0, float))
    assert (moved > 0).all() and moved.max() < 1e-10  # N(0, 1e-24): a few 1e-12 at most
    assert not np.array_equal(x0[0], x0[1])


def test_erratic_cells_are_drawn_as_the_median_with_the_p5_p95_band(tmp_path):
    frame = load([fake_reproduce(tmp_path / "r")])
    # the fake run of seed k has e = 0.01 (k + 1): seeds 0..16 give 0.01..0.17 at every t
    t, med, lo, hi = figures._median_band(figures._side(frame, cell_runs(frame, 1, ("type1", "baseline"))), "errors", 0)
    assert np.stack([med, lo, hi]) == pytest.approx(np.repeat([[0.09], [0.018], [0.162]], T.size, axis=1))
    figs = figures.pair_figures(frame, tmp_path / "out", {}, replicas_of(tmp_path / "r"))
    assert [f["number"] for f in figs] == [6, 7, 8]  # case 2 has no cell of the paper pair
    ax = figs[1]["figure"].axes[0]  # Fig. 7, e1: the erratic type-1 cell as its median and band
    (median,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("type-1") and "erratic" in ln.get_label()]
    np.testing.assert_allclose(median.get_ydata(), 0.09, rtol=1e-12)
    (band,) = [c for c in ax.collections if c.get_label() == "type-1: p5-p95 band"]
    y = band.get_paths()[0].vertices[:, 1]
    np.testing.assert_allclose(sorted(set(np.round(y, 12))), [0.018, 0.162], rtol=1e-9)


def test_guard_command_passes_on_the_same_replicas_and_fails_on_a_moved_stable_number(tmp_path, capsys):
    fake_reproduce(tmp_path / "a")
    out = tmp_path / "reports"
    assert cli.main([str(tmp_path / "a"), "--out", str(out), "--no-figures"]) == 0
    committed = ["--committed", str(out / "replicas.csv"), "--claims", str(out / "claims.json")]
    capsys.readouterr()
    assert cli.main(["guard", str(tmp_path / "a")] + committed) == 0
    assert "all within their committed bands" in capsys.readouterr().out
    fake_reproduce(tmp_path / "b", stable_scale=1.001)
    assert cli.main(["guard", str(tmp_path / "b")] + committed) == 1
    printed = capsys.readouterr().out.splitlines()
    assert sum(line.startswith("case1/it2/iait2f IA") for line in printed) == 4
    assert printed[-1].endswith(f"{len(printed) - 1} violations")


def test_erratic_digits_follow_the_band_width_and_replicas_csv_digits_the_spread():
    from it2exp.report.render import fixed as fmt  # the tables print every measured value through it
    # a band [13, 1467] is 1454 wide, 1500 to two significant digits: rounded to hundreds
    assert replicas_mod.band_decimals(13.0, 1467.0, 3) == -2
    assert (fmt(953.0, -2), fmt(13.0, -2), fmt(1467.0, -2)) == ("1000", "0", "1500")
    assert replicas_mod.band_decimals(0.41, 0.43, 3) == 3  # 0.020 wide: capped at the tables' 3
    # a relative spread of 3.1e-6 supports 1 + 5 = 6 significant digits; 0 the most, 0.8 the fewest
    assert [replicas_mod.supported_digits(s) for s in (3.1e-6, 0.0, 0.8)] == [6, 10, 2]


@pytest.mark.parametrize("which,text,fragment", [
    ("--committed", None, "--committed {path}: No such file or directory"),
    ("--claims", None, "--claims {path}: No such file or directory"),
    ("--claims", "not json", "--claims {path}: JSONDecodeError: "),
], ids=["committed-missing", "claims-missing", "claims-not-json"])
def test_guard_names_the_option_of_a_committed_file_it_cannot_read(tmp_path, capsys, which, text, fragment):
    """(27.15, not in the issue) `it2exp-report guard FRESH --committed C --claims J` with one
    of C, J missing or not JSON: exit 2, one line naming the option and the file (it was the
    bare OS message, `[Errno 2] ... 'reports/replicas.csv'`, whichever option it came from)."""
    fake_reproduce(tmp_path / "a")
    out = tmp_path / "reports"
    assert cli.main([str(tmp_path / "a"), "--out", str(out), "--no-figures"]) == 0
    files = {"--committed": out / "replicas.csv", "--claims": out / "claims.json"}
    files[which] = tmp_path / "edited"
    if text is not None:
        files[which].write_text(text)
    capsys.readouterr()
    args = ["guard", str(tmp_path / "a")] + [a for k, v in files.items() for a in (k, str(v))]
    assert cli.main(args) == 2
    line, = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("it2exp-report guard: error: " + fragment.format(path=files[which])), line
