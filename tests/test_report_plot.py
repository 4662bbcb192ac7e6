"""`it2exp-report plot RUN_DIR`: one run's picture, checked by content on every plant.

Each plant runs through `it2exp-run` for 1 s (two seeds, x(0) perturbed so they differ).
The oracle is the traces file read here with h5py: the plotted lines' data must equal the
stored t, y, y_ref, y - y_ref and u of each drawn seed, and every axis must carry the
file's output/input names and units.
"""
from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest
import yaml

from it2exp.report import cli, plot

# The vertical arm runs the PD comparator: the picture does not depend on the controller,
# and tests/test_comparators.py compiles that pair's loop already (one compile fewer).
PLANTS = (("robot2dof", "iait2f"), ("robot2dof_vertical", "pd"), ("inverted_pendulum", "iait2f"),
          ("belt_mass", "iait2f"))


def _run(plant, d, controller="iait2f"):
    subprocess.run([sys.executable, "-m", "it2exp.runner", f"plant={plant}", f"controller={controller}",
                    "sim.horizon=1", "seeds=2", "perturbation=small", f"hydra.run.dir={d}"], check=True,
                   capture_output=True)
    return d


@pytest.fixture(scope="module", params=PLANTS, ids=[plant for plant, _ in PLANTS])
def run_dir(request, tmp_path_factory):
    plant, controller = request.param
    return _run(plant, tmp_path_factory.mktemp(plant) / "run", controller)


@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    return _run("belt_mass", tmp_path_factory.mktemp("one") / "run")


def _stored(run_dir):
    with h5py.File(run_dir / "traces.h5", "r") as h5:
        names = {k: [str(v.decode() if isinstance(v, bytes) else v) for v in h5.attrs[k]]
                 for k in ("output_names", "output_units", "input_names", "input_units")}
        runs = {int(g.attrs["seed"]): {k: g[k][()] for k in ("t", "y", "y_ref", "u")} for g in h5["runs"].values()}
        plant = yaml.safe_load(h5.attrs["config"])["plant"]["name"]
    for r in runs.values():
        for k in ("y", "y_ref", "u"):
            r[k] = r[k].reshape(len(r["t"]), -1)
    return names, runs, plant


def _line(ax, label):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line.get_xdata(), line.get_ydata()


def test_the_panels_are_the_traces_with_their_names_and_units(run_dir):
    names, runs, plant = _stored(run_dir)
    fig, stem = plot.build(run_dir, "0,1")
    m, r = len(names["output_names"]), len(names["input_names"])
    axes = np.array(fig.axes).reshape(max(m, r), 3)
    assert plant in fig._suptitle.get_text()
    for seed in (0, 1):
        run = runs[seed]
        for i in range(m):
            for column, expected in ((0, run["y"][:, i]), (1, run["y"][:, i] - run["y_ref"][:, i])):
                t, y = _line(axes[i][column], f"seed {seed}")
                np.testing.assert_array_equal(t, run["t"])
                np.testing.assert_array_equal(y, expected)
        for j in range(r):
            t, u = _line(axes[j][2], f"seed {seed}")
            np.testing.assert_array_equal(u, run["u"][:, j])
    assert not np.array_equal(runs[0]["y"], runs[1]["y"])  # two seeds, two pictures
    for i in range(m):
        np.testing.assert_array_equal(_line(axes[i][0], "reference")[1], runs[0]["y_ref"][:, i])
        name, unit = names["output_names"][i], names["output_units"][i]
        assert axes[i][0].get_ylabel() == f"{name} [{unit}]"
        assert axes[i][1].get_ylabel() == f"e{i + 1} = {name} - ref [{unit}]"
        assert axes[i][0].get_xlabel() == "t [s]"
    for j in range(r):
        assert axes[j][2].get_ylabel() == f"{names['input_names'][j]} [{names['input_units'][j]}]"


def test_the_command_writes_png_and_pdf_outside_the_run_directory(run_dir, tmp_path, capsys):
    before = sorted(p.name for p in run_dir.iterdir())
    out = tmp_path / "plots"
    assert cli.main(["plot", str(run_dir), "--out", str(out)]) == 0
    (png,) = out.glob("*.png")
    (pdf,) = out.glob("*.pdf")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and pdf.read_bytes()[:5] == b"%PDF-"
    cfg = yaml.safe_load((run_dir / ".hydra" / "config.yaml").read_text())
    # the documented stem <case>_<approximator>-<controller>, read from the run's own config
    assert png.stem == pdf.stem == f"{cfg['name']}_{cfg['approximator']['kind']}-{cfg['controller']['kind']}"
    assert sorted(p.name for p in run_dir.iterdir()) == before  # it2exp-run's directory untouched


@pytest.mark.parametrize("seeds, words", [("7", "--seeds: 7 not in the file (its seeds: 0, 1)"),
                                          ("a,b", "--seeds: not a comma-separated list of integers")])
def test_bad_seeds_are_one_line_and_leave_nothing(one_run, tmp_path, capsys, seeds, words):
    assert cli.main(["plot", str(one_run), "--seeds", seeds, "--out", str(tmp_path / "p")]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
