"""`it2exp-report sweep DIR`: a page for a user's multirun over a key no ablation has.

The sweep is the issue's example, `-m experiment=case3 controller.rho=0.02,0.04,0.08
seeds=8 perturbation=small`, on a 1 s horizon. Oracles: the runner's own metrics.csv of
each job (medians and percentiles by numpy), the Wilson interval in closed form, and the
page's command itself, run again into another directory, which must give the same numbers.
"""
from __future__ import annotations

import csv
import shlex
import subprocess
import sys

import numpy as np
import pytest
import yaml

from it2exp.report import cli

pytestmark = pytest.mark.slow  # the CLI in subprocesses, as `slow` means (make test-fast leaves them out)

SWEEP = ["experiment=case3", "controller.rho=0.02,0.04,0.08", "seeds=8", "perturbation=small", "sim.horizon=1"]


def _multirun(args, cwd):
    subprocess.run([sys.executable, "-m", "it2exp.runner", "-m", *args], check=True, capture_output=True, cwd=cwd)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    _multirun(SWEEP + ["hydra.sweep.dir=rho"], root)
    assert cli.main(["sweep", str(root / "rho"), "--out", str(root / "page")]) == 0
    return root


def _points(path):
    return list(csv.DictReader(open(path, encoding="utf-8")))


def _job_metrics(job):
    rows = list(csv.DictReader(open(job / "metrics.csv", encoding="utf-8")))
    rho = yaml.safe_load(open(job / ".hydra" / "config.yaml"))["controller"]["rho"]
    return rho, rows


def test_medians_bands_and_diverged_share_are_the_runners_numbers(page):
    points = {float(p["controller.rho"]): p for p in _points(page / "page" / "points.csv")}
    assert sorted(points) == [0.02, 0.04, 0.08]
    for job in sorted((page / "rho").glob("[0-9]*")):
        rho, rows = _job_metrics(job)
        p = points[rho]
        ok = [r for r in rows if r["status"] == "ok"]
        assert (int(p["runs"]), int(p["diverged"])) == (8, 8 - len(ok))
        for metric in ("IAE_1", "IAE_2", "IAU_1", "IAU_2"):
            v = np.array([float(r[metric]) for r in ok])
            assert float(p[metric]) == pytest.approx(np.median(v), rel=1e-9)
            assert (float(p[f"{metric}_p5"]), float(p[f"{metric}_p95"])) == pytest.approx(
                tuple(np.percentile(v, (5, 95))), rel=1e-9)
        k, n, z = 8 - len(ok), 8, 1.959963984540054  # Wilson score interval in closed form
        centre, half = (k / n + z**2 / (2 * n)) / (1 + z**2 / n), z / (1 + z**2 / n) * np.sqrt(
            k / n * (1 - k / n) / n + z**2 / (4 * n**2))
        assert (float(p["diverged_low"]), float(p["diverged_high"])) == pytest.approx(
            (max(centre - half, 0.0), centre + half), rel=1e-9, abs=1e-12)  # points.csv: 10 digits


def test_the_text_says_what_the_configs_show(page):
    text = (page / "page" / "README.md").read_text()
    assert "# Sweep: controller.rho" in text
    assert "`controller.rho` ∈ {0.02, 0.04, 0.08}" in text
    assert "Random sources: x(0) + N(0, 0.05²) (`plant.x0_noise_std`), drawn per seed." in text
    assert "8 per job (seeds 0, 1, 2, 3, 4, 5, 6, 7), the same in every job" in text
    assert "Horizon 1.0 s" in text and "case3/it2/iait2f" in text
    assert "no random source" not in text and "ablation" not in text and "make " not in text


def test_the_pages_command_regenerates_the_same_numbers(page):
    text = (page / "page" / "README.md").read_text()
    (line,) = [ln for ln in text.splitlines() if ln.startswith("it2exp-run -m ")]
    args = shlex.split(line)[2:]
    assert [a for a in args if not a.startswith("hydra.sweep.dir=")] == SWEEP
    _multirun([a for a in args if not a.startswith("hydra.sweep.dir=")] + ["hydra.sweep.dir=again"], page)
    assert cli.main(["sweep", str(page / "again"), "--out", str(page / "page2")]) == 0
    first, second = _points(page / "page" / "points.csv"), _points(page / "page2" / "points.csv")
    assert first == second


def test_a_sweep_without_a_random_source_says_so(tmp_path):
    _multirun(["experiment=case1", "controller.rho=0.02,0.04", "seeds=2", "sim.horizon=0.5", "hydra.sweep.dir=s"],
              tmp_path)
    assert cli.main(["sweep", str(tmp_path / "s"), "--out", str(tmp_path / "p"), "--no-figures"]) == 0
    text = (tmp_path / "p" / "README.md").read_text()
    assert "Random sources: none: the seeds of a setting repeat one computation" in text
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == [".it2exp-report", "README.md", "points.csv"]


@pytest.mark.parametrize("name,text,fragment", [
    ("overrides.yaml", "[controller.rho=0.02, ", "overrides.yaml: not readable YAML (ParserError)"),
    ("overrides.yaml", "controller.rho: 0.02\n", "overrides.yaml: not a list of overrides"),
    ("hydra.yaml", "hydra: {job: {num: first}}\n", "hydra.yaml: hydra.job.num is 'first', not a number"),
    # valid YAML, a valid override, but not what the job ran (the page's command would not give it)
    ("overrides.yaml", "- experiment=case1\n- controller.rho=0.08\n",
     "overrides.yaml: 'controller.rho=0.08', but its traces were run with controller.rho=0.04"),
    ("overrides.yaml", "- sim.horizon=[oops\n", "overrides.yaml: 'sim.horizon=[oops' is not an override"),
], ids=["overrides-not-yaml", "overrides-not-a-list", "job-num-not-a-number", "overrides-another-value",
        "overrides-not-an-override"])
def test_an_edited_job_provenance_is_one_line(tmp_path, capsys, name, text, fragment):
    """(27.13, not in the issue) `it2exp-report sweep S --out P` where job 1's .hydra/<name> was
    overwritten (it used to be a yaml traceback, or a TypeError): exit 2, one line naming the
    file, no P made."""
    _multirun(["experiment=case1", "controller.rho=0.02,0.04", "seeds=1", "sim.horizon=0.5", "hydra.sweep.dir=s"],
              tmp_path)
    edited = tmp_path / "s" / "1" / ".hydra" / name
    edited.write_text(text)
    capsys.readouterr()
    assert cli.main(["sweep", str(tmp_path / "s"), "--out", str(tmp_path / "p"), "--no-figures"]) == 2
    line, = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"it2exp-report sweep: error: {edited.parent}/") and fragment in line, line
    assert not (tmp_path / "p").exists()


AS_OTHER_CODE = """
import sys
import it2exp.runner as runner
runner.code_fingerprint = lambda cfg=None: "0ther0c0de000000"
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


def test_a_point_of_two_code_versions_is_refused(tmp_path, capsys):
    """(27.8, not in the issue) A sweep in two seed batches, `-m controller.rho=0.02,0.04
    seeds=[0]` into s/a and the same with `seeds=[1]` into s/b by other code: each point
    (rho, cell) holds a run of each version. `it2exp-report sweep s --out p`: exit 2, one line
    naming a file of each version and the point, no p (the point's median used to mix them)."""
    base = ["-m", "experiment=case1", "controller.rho=0.02,0.04", "sim.horizon=0.5", "n_jobs=1"]
    subprocess.run([sys.executable, "-m", "it2exp.runner", *base, "seeds=[0]", "hydra.sweep.dir=s/a"], check=True,
                   capture_output=True, cwd=tmp_path)
    subprocess.run([sys.executable, "-c", AS_OTHER_CODE, *base, "seeds=[1]", "hydra.sweep.dir=s/b"], check=True,
                   capture_output=True, cwd=tmp_path)
    capsys.readouterr()
    assert cli.main(["sweep", str(tmp_path / "s"), "--out", str(tmp_path / "p"), "--no-figures"]) == 2
    line, = capsys.readouterr().err.strip().splitlines()
    assert "were computed by 2 code versions (code_fingerprint)" in line, line
    assert str(tmp_path / "s" / "a" / "0" / "traces.h5") in line and str(tmp_path / "s" / "b" / "0" / "traces.h5") in line
    assert not (tmp_path / "p").exists()


def test_a_single_run_is_not_a_sweep(tmp_path, capsys):
    """(27.13, not in the issue) `it2exp-report sweep RUN` on a single run's directory (its
    hydra.yaml's job number is Hydra's '???'; a ValueError traceback before): exit 2, one line
    saying nothing was swept, no page."""
    subprocess.run([sys.executable, "-m", "it2exp.runner", "experiment=case1", "sim.horizon=0.5", "n_jobs=1",
                    "hydra.run.dir=r"], check=True, capture_output=True, cwd=tmp_path)
    capsys.readouterr()
    assert cli.main(["sweep", str(tmp_path / "r"), "--out", str(tmp_path / "p"), "--no-figures"]) == 2
    line, = capsys.readouterr().err.strip().splitlines()
    assert line == f"it2exp-report sweep: error: {tmp_path / 'r'}: its jobs differ in no key besides the cell; nothing was swept"
    assert not (tmp_path / "p").exists()
