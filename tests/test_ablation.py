"""Ablations: each spec has its sweep file (and the other way round), every swept setting
passes the config checks, the page is built from the stored configs, and `make ablations`
regenerates every page from its sweep."""
from __future__ import annotations

import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from it2exp import traces
from it2exp.compose import register_schema
from it2exp.experiment import check
from it2exp.report import ReportError
from it2exp.report import ablation
from it2exp.report import cli as report_cli

from conftest import CONF, REPO
from test_report import md_rows


def _sweep(name):
    cfg = yaml.safe_load((CONF / "experiment" / f"ablation_{name}.yaml").read_text())
    return cfg, cfg["hydra"]["sweeper"]["params"]


def test_every_ablation_has_its_sweep_file_and_make_target():
    files = {p.stem.removeprefix("ablation_") for p in (CONF / "experiment").glob("ablation_*.yaml")}
    assert files == set(ablation.ABLATIONS)
    assert set(ablation.PAGES) <= files  # no page words for a sweep that is not there
    make = (REPO / "Makefile").read_text()
    listed = next(line for line in make.splitlines() if line.startswith("ABLATIONS :="))
    # the Makefile names no ablation: its list is the sweep files'
    assert listed == "ABLATIONS := $(patsubst conf/experiment/ablation_%.yaml,%,$(wildcard conf/experiment/ablation_*.yaml))"
    for name, spec in ablation.ABLATIONS.items():
        cfg, params = _sweep(name)
        assert spec.swept in params, name
        assert cfg["defaults"][0] == spec.case and cfg["hydra"]["sweep"]["dir"] == f"experiments/ablations/{name}"


@pytest.mark.slow
def test_every_swept_setting_composes_and_passes_the_checks():
    """Each sweep file composes (with the first cell of its sweep), and each swept value, set into
    that config as Hydra parses it, passes every check that needs no simulation; the paper's
    or our default setting is among the values of every sweep."""
    register_schema()
    GlobalHydra.instance().clear()
    parser = OverridesParser.create()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        for name, spec in ablation.ABLATIONS.items():
            _, params = _sweep(name)
            cells = [f"{k}={_values(parser, k, v)[0]}" for k, v in params.items() if k in ("approximator", "controller")]
            base = compose("config", overrides=[f"experiment=ablation_{name}", *cells])
            settings = set()
            for value in _values(parser, spec.swept, params[spec.swept], python=spec.swept == spec.key):
                if spec.swept == spec.key:  # a value: set it as Hydra parsed it
                    cfg = base.copy()
                    OmegaConf.update(cfg, spec.key, value, merge=False)
                else:  # an option of the sweep's own group: a plain `_global_` file, merged as Hydra would
                    group = spec.swept.split("@")[0]
                    cfg = OmegaConf.merge(base, OmegaConf.load(CONF / group / f"{value}.yaml"))
                check(cfg)
                settings.add(spec.setting(_get(cfg, spec.key)))
            assert spec.default in settings, name
            assert spec.paper is None or spec.paper in settings, name
    GlobalHydra.instance().clear()


def _values(parser, key, value, python: bool = False) -> list:
    """The values of a sweep override (as strings for the command line, or as Python values)."""
    override = parser.parse_override(f"{key}={value}")
    if override.is_sweep_override():
        return list(override.sweep_iterator() if python else override.sweep_string_iterator())
    return [override.value() if python else override.get_value_element_as_str()]


def _get(cfg, dotted):
    node = cfg
    for part in dotted.split("."):
        node = node[part]
    return list(node) if hasattr(node, "__len__") and not isinstance(node, str) else node


def _write_job(path: Path, delta, approx, ctrl, iae, status="ok", horizon=20.0, overrides=None, x0_noise=0.0,
               name="ablation_delta", switches=None):
    """One job of a delta sweep; `overrides` its .hydra/overrides.yaml (default: those of
    `it2exp-run -m experiment=ablation_delta`), [] for none; `switches` (delay kind,
    hysteresis enabled) stored when given."""
    config = {"name": name, "approximator": {"kind": approx, "delta": delta},
              "controller": {"kind": ctrl}, "sim": {"horizon": horizon, "dt": 0.01},
              "plant": {"x0_noise_std": x0_noise}}
    if switches is not None:
        config.update(delay={"kind": switches[0]}, hysteresis={"enabled": switches[1]})
    path.mkdir(parents=True, exist_ok=True)
    if overrides is None:
        overrides = ["experiment=ablation_delta", f"approximator={approx}", f"controller={ctrl}",
                     f"approximator.delta={delta}"]
    if overrides:
        (path / ".hydra").mkdir()
        (path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    with h5py.File(path / "traces.h5", "w") as h5:
        traces.write_meta(h5, config=yaml.safe_dump(config), config_hash=traces.config_hash(config), seeds=[0])
        traces.write_run(h5, {"seed": 0, "status": status, "diverged_time": np.nan if status == "ok" else 1.0,
                              "datasets": {"t": np.array([0.0, 1.0]), "y": np.zeros((2, 2)),
                                           "y_ref": np.zeros((2, 2)), "u": np.zeros((2, 2))},
                              "metrics": {"IAE": [iae, 2 * iae], "IAU": [10 * iae, 20 * iae]}})


def test_page_from_a_sweep(tmp_path):
    sweep = tmp_path / "delta"
    for d in (0.0, 0.25, 0.5, 1.0):
        for ctrl in ("iait2f", "baseline"):
            _write_job(sweep / f"approximator.delta={d},controller={ctrl}", d, "it2", ctrl,
                       1.0 + d if ctrl == "iait2f" else 3.0, status="diverged" if (d, ctrl) == (1.0, "baseline") else "ok")
    out = tmp_path / "out"
    r = ablation.write_page("delta", sweep, out)
    assert len(r["points"]) == 8
    text = (out / "delta.md").read_text()
    rows = md_rows(text)
    assert ["0.5 (paper, default)", "it2+iait2f", "1/1", "1.5", "3", "15", "30"] in rows
    assert ["1.0", "it2+baseline", "0/1 diverged", "—", "—", "—", "—"] in rows
    assert "make ablation-delta" in text and "![delta](delta.png)" in text
    assert "1 run(s) per point (no random source: the paper's deterministic scenario)." in text
    assert ablation.sensitivity(r["points"]).loc[("it2", "iait2f"), "IAE_1"] == pytest.approx(2.0)  # 2.0 / 1.0
    assert (out / "delta.png").stat().st_size > 10_000
    # the index page
    assert report_cli.main(["ablation", "--all", "--root", str(tmp_path), "--out", str(out), "--no-figures"]) == 0
    index = (out / "README.md").read_text()
    assert "[Footprint width δ](delta.md)" in index and "`make ablation-reducer`" in index
    # a stray job of another config in the sweep directory is refused, naming the key
    _write_job(sweep / "stray", 0.75, "it2", "iait2f", 1.0, horizon=10.0)
    with pytest.raises(ReportError, match="sim.horizon"):
        ablation.load(ablation.ABLATIONS["delta"], sweep)


# the delay and hysteresis of conf/experiment/case<N>.yaml (delay: none / paper; hysteresis: none / case3)
CASE_SWITCHES = {1: ("none", False), 2: ("sinusoidal", False), 3: ("sinusoidal", True)}


@pytest.mark.parametrize("page,runs_case,name", [
    ("delta", 1, "case1"),  # `it2exp-run -m experiment=case1 approximator.delta=0.0,0.5` (case 3's ablation)
    ("delta", 2, "ablation_delta"),  # (another member) the ablation's own name on case-2 runs
    ("delay", 3, "case3"),  # (another member) the delay ablation builds on case 2
], ids=["delta-on-case1", "delta-on-case2-named-ablation", "delay-on-case3"])
def test_a_sweep_of_another_case_is_refused(tmp_path, capsys, page, runs_case, name):
    """(27.7, not in the issue) `it2exp-report ablation PAGE --dir D --out O`, D's runs of
    another case than the ablation builds on (the page said "Scenario: case3" of case-1
    runs): exit 2, one line naming a file, its case and the ablation's, no O."""
    sweep = tmp_path / "d"
    for d in (0.0, 0.5):
        _write_job(sweep / f"d{d}", d, "it2", "iait2f", 1.0, name=name, switches=CASE_SWITCHES[runs_case])
    spec = ablation.ABLATIONS[page]
    capsys.readouterr()
    assert report_cli.main(["ablation", page, "--dir", str(sweep), "--out", str(tmp_path / "o"), "--no-figures"]) == 2
    line, = capsys.readouterr().err.strip().splitlines()
    assert f"{sweep / 'd0.0' / 'traces.h5'}: its config (delay.kind={CASE_SWITCHES[runs_case][0]}, " in line, line
    assert f"is case{runs_case}, but ablation {page} builds on {spec.case}" in line, line
    assert not (tmp_path / "o").exists()


def test_a_sweep_of_the_ablations_case_is_accepted(tmp_path):
    """The same sweep with case 3's delay and hysteresis: the delta page is written."""
    for d in (0.0, 0.5):
        _write_job(tmp_path / "d" / f"d{d}", d, "it2", "iait2f", 1.0, switches=CASE_SWITCHES[3])
    assert len(ablation.write_page("delta", tmp_path / "d", tmp_path / "o", figures=False)["points"]) == 2


def test_make_ablations_regenerates_every_page_from_its_sweep():
    proc = subprocess.run(["make", "--no-print-directory", "-n", "-o", ".venv/.installed", "ablations"], cwd=REPO, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    for name in ablation.ABLATIONS:
        run = [i for i, line in enumerate(lines) if f"experiment=ablation_{name} " in line]
        page = [i for i, line in enumerate(lines) if f"it2exp-report ablation {name} " in line]
        assert len(run) == 1 and len(page) == 1 and run[0] < page[0], name
    assert "it2exp-report ablation --all" in lines[-1]


@pytest.mark.slow
def test_one_ablation_end_to_end(tmp_path):
    """`make ablation-reducer` with a tiny horizon: the sweep, then its page."""
    proc = subprocess.run(["make", "-o", ".venv/.installed", "ablation-reducer", f"ABL_ROOT={tmp_path}",
                           f"ABL_OUT={tmp_path / 'out'}",
                           "ABL_ARGS=sim.horizon=0.05 n_jobs=1 hydra.sweeper.params.controller=iait2f"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = (tmp_path / "out" / "reducer.md").read_text()
    assert {r[0] for r in md_rows(text)[2:]} >= {"km (default)", "eiasc", "nie_tan"}
    points = ablation.load(ablation.ABLATIONS["reducer"], tmp_path / "reducer")[0]
    points = points.set_index(["setting", "approximator", "controller"]).sort_index()
    km, eiasc = points.loc["km", "IAE_1"], points.loc["eiasc", "IAE_1"]
    assert len(km) and set(km.index) == set(eiasc.index)
    for cell in km.index:  # two exact reducers: the same centroid, the same closed loop
        assert km[cell] == pytest.approx(eiasc[cell], rel=1e-9)


# --------------------------------------------------------------------------- calibration
@pytest.mark.slow
def test_calibration_a_shorter_horizon_is_the_start_of_a_longer_run():
    """Why the calibration simulates once: the metrics of a T-second run equal those of the
    first T seconds of a longer one (deterministic runs), recomputed from the traces."""
    from it2exp.compose import compose as compose_cfg
    from it2exp.experiment import run_batch
    from it2exp.metrics import tracking_metrics

    args = ["experiment=case3", "approximator=it2", "controller=iait2f"]
    long = run_batch(compose_cfg(args + ["sim.horizon=0.2"]), [0])[0]
    short = run_batch(compose_cfg(args + ["sim.horizon=0.1"]), [0])[0]
    d = long["datasets"]
    keep = d["t"] <= 0.1 + 1e-9
    again = tracking_metrics(d["t"][keep], d["y"][keep], d["y_ref"][keep], d["u"][keep])
    for name in ("IAE", "IAU"):
        np.testing.assert_allclose(again[name], short["metrics"][name], rtol=1e-12, atol=0)


def test_a_users_sweep_gets_no_sentence_its_configs_do_not_show(tmp_path):
    """The issue's case: a user's `-m` sweep (not conf/experiment/ablation_delta.yaml) with
    x(0) noise on. The page names the jobs' own command and the random source, and neither
    `make ablation-delta`, the ablation's yaml, nor "no random source"."""
    sweep = tmp_path / "mine"
    for d in (0.0, 0.5):
        _write_job(sweep / f"d{d}", d, "it2", "iait2f", 1.0 + d, x0_noise=0.05,
                   overrides=[f"approximator.delta={d}", "perturbation=small", "seeds=1"])
    ablation.write_page("delta", sweep, tmp_path / "out", figures=False)
    text = (tmp_path / "out" / "delta.md").read_text()
    assert "`it2exp-run -m approximator.delta=0.0,0.5 perturbation=small seeds=1 hydra.sweep.dir=" in text
    assert "random sources: x(0) + N(0, 0.05²) (`plant.x0_noise_std`), drawn per seed)" in text
    assert "make ablation" not in text and "ablation_delta.yaml" not in text and "no random source" not in text
    for d in (0.0, 0.5):  # without overrides, the page says the command is not known
        (sweep / f"d{d}" / ".hydra" / "overrides.yaml").unlink()
    ablation.write_page("delta", sweep, tmp_path / "out", figures=False)
    assert "so the command that made the runs is not known" in (tmp_path / "out" / "delta.md").read_text()
