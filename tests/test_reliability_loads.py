"""Every report page believes a traces file only once it verifies (issue 27.9).

The stored metrics, statuses and seeds are a cache of the data. The report's one loader
(`frame.runs`) checks them against the data (`traces.verify`) for every page. Each test
edits one file of real runs with h5py and runs a page: `it2exp-report <page> ... --out OUT`
gives exit 2 and one line naming the file and the run, and OUT, a page written from the
unedited runs, stays exactly as it was. Edits marked "(not in the issue)" are other
members of the class.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import h5py
import pytest

from it2exp import traces
from it2exp.report import cli

from conftest import CLI, cli_environment

pytestmark = pytest.mark.slow

PAIR = {"it2": "iait2f", "type1": "baseline"}  # the paper's pair: what the calibration page reads


def _multirun(*args):
    proc = subprocess.run([str(CLI), "--multirun", "seeds=2", "n_jobs=1", *args], env=cli_environment(),
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """cases/: cases 1-3 x the paper's pair (5 s); delta/: an ablation_delta sweep (1 s)."""
    root = tmp_path_factory.mktemp("loads")
    for approximator, controller in PAIR.items():
        _multirun("experiment=case1,case2,case3", f"approximator={approximator}", f"controller={controller}",
                  "sim.horizon=5", f"hydra.sweep.dir={root / 'cases' / approximator}",
                  "hydra.sweep.subdir=${name}")
    _multirun("experiment=ablation_delta", "approximator.delta=0.0,0.5", "sim.horizon=1",
              f"hydra.sweep.dir={root / 'delta'}")
    return root


# (page, its arguments with {input}, the input directory, the --out name)
PAGES = {
    "montecarlo": (["montecarlo", "{input}", "--no-figures"], "cases", "mc"),
    "comparators": (["comparators", "{input}", "--no-figures"], "cases", "cmp"),
    "calibration": (["calibration", "{input}"], "cases", "calibration.md"),
    "ablation": (["ablation", "delta", "--dir", "{input}", "--no-figures"], "delta", "abl"),
    "sweep": (["sweep", "{input}", "--no-figures"], "delta", "sweep"),
    "reproduce": (["{input}", "--no-figures"], "cases", "repro"),  # the paper's pages (verified before)
}


def _args(page: str, source: Path, out: Path) -> list[str]:
    args, _, _ = PAGES[page]
    return [a.format(input=source) for a in args] + ["--out", str(out)]


@pytest.fixture(scope="module")
def pages(inputs, tmp_path_factory) -> Path:
    """Each page written once from the unedited runs (exit 0): the OUT the edited runs must not touch."""
    outs = tmp_path_factory.mktemp("pages")
    for page, (_, source, name) in PAGES.items():
        assert cli.main(_args(page, inputs / source, outs / name)) == 0, page
    return outs


def _snapshot(path: Path) -> dict:
    files = sorted(path.rglob("*")) if path.is_dir() else [path]
    return {str(p): p.read_bytes() for p in files if p.is_file()}


def _set(name, value):
    def edit(group):
        group.attrs[name] = value(group.attrs[name]) if callable(value) else value
    return edit


def _forged_iau(group):
    """IAU doubled and run_digest recomputed to match: only the traces tell."""
    group.attrs["IAU"] = group.attrs["IAU"] * 2.0
    names = traces._attr(group.attrs["metric_names"])
    metrics = {k: group.attrs[k] for k in names}
    group.attrs["run_digest"] = traces.run_digest(int(group.attrs["seed"]), str(group.attrs["status"]),
                                                  float(group.attrs["diverged_time"]), metrics,
                                                  {k: group[k][()] for k in group})


def _diverged(group):
    group.attrs["status"] = "diverged"
    group.attrs["diverged_time"] = 0.5


# (run edited, the edit of its group or None to delete it, a fragment of the line)
EDITS = {
    "IAE-halved": ("seed_000000", _set("IAE", lambda v: v * 0.5), "run seed_000000: IAE is "),
    "group-deleted": ("seed_000001", None, "the root seeds list 1 with no complete run"),
    "seed-edited": ("seed_000001", _set("seed", 7), "run seed_000001: its seed attribute is 7"),
    # (not in the issue) a status and its time edited together, consistent with each other
    "marked-diverged": ("seed_000000", _diverged, "run seed_000000: IAE is "),  # a diverged run's are NaN
    # (not in the issue) another metric, with the digest forged to match
    "IAU-forged": ("seed_000001", _forged_iau, "run seed_000001: IAU is "),
}


@pytest.mark.parametrize("edit", EDITS)
@pytest.mark.parametrize("page", PAGES)
def test_every_page_refuses_an_edited_file_and_leaves_its_out_as_it_was(inputs, pages, tmp_path, capsys, page, edit):
    """`it2exp-report <page> EDITED --out OUT`: exit 2, one line `... error: <file>: <what>; the
    file is damaged or was edited ...`, OUT byte for byte the page of the unedited runs."""
    _, source, name = PAGES[page]
    copy = tmp_path / source
    shutil.copytree(inputs / source, copy)
    path = sorted(copy.rglob("traces.h5"))[0]
    rid, change, fragment = EDITS[edit]
    with h5py.File(path, "a") as h5:
        if change is None:
            del h5["runs"][rid]
        else:
            change(h5["runs"][rid])
    out = pages / name
    before = _snapshot(out)
    capsys.readouterr()
    assert cli.main(_args(page, copy, out)) == 2
    line, = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"it2exp-report{'' if page == 'reproduce' else ' ' + page}: error: {path}: "), line
    assert fragment in line and "the file is damaged or was edited" in line, line
    assert _snapshot(out) == before

