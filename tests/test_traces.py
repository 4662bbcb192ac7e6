"""traces.h5 schema: write/read round trip, half-written runs, metrics table, config hash,
and the layout of a real run against the contract in docs/design.md."""
from __future__ import annotations

import math

import h5py
import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from it2exp import traces


def _result(seed: int, T: int = 5, m: int = 2, n: int = 4, status: str = "ok") -> dict:
    rng = np.random.default_rng(seed)
    return {
        "seed": seed,
        "status": status,
        "diverged_time": 0.03 if status == "diverged" else math.nan,
        "datasets": {"t": np.arange(T) * 0.01, "y": rng.standard_normal((T, m)), "y_ref": np.zeros((T, m)),
                     "u": rng.standard_normal((T, m)), "u_applied": rng.standard_normal((T, m)),
                     "x": rng.standard_normal((T, n)), "x_hat": rng.standard_normal((T, n)),
                     "theta0_hat": rng.standard_normal(T)},
        "metrics": {"IAE": rng.random(m), "IAU": rng.random(m), "RMSE": rng.random(m)},
    }


def _file(path, results, **meta):
    with h5py.File(path, "w") as h5:
        traces.write_meta(h5, config="a: 1\n", config_hash="abc", meta={"output_names": ["q1", "q2"], "dt": 0.01, **meta})
        for r in results:
            traces.write_run(h5, r)


def test_round_trip(tmp_path):
    path = tmp_path / "traces.h5"
    results = [_result(3), _result(1, status="diverged")]
    _file(path, results)
    meta, runs = traces.read_traces(path)
    assert meta["config"] == "a: 1\n" and meta["config_hash"] == "abc"
    assert meta["output_names"] == ["q1", "q2"] and meta["dt"] == 0.01
    assert meta["schema_version"] == traces.SCHEMA_VERSION
    assert list(runs) == ["seed_000001", "seed_000003"]  # ordered by seed
    for r in results:
        got = runs[traces.run_id(r["seed"])]
        assert got["seed"] == r["seed"] and got["status"] == r["status"]
        assert got["diverged_time"] == r["diverged_time"] or (math.isnan(got["diverged_time"]) and math.isnan(r["diverged_time"]))
        for name, data in r["datasets"].items():
            np.testing.assert_array_equal(got["datasets"][name], data)
        for name, value in r["metrics"].items():
            np.testing.assert_array_equal(got["metrics"][name], value)
    _, light = traces.read_traces(path, datasets=["t"])
    assert set(light["seed_000001"]["datasets"]) == {"t"}


def test_half_written_run_is_ignored_and_replaced(tmp_path):
    path = tmp_path / "traces.h5"
    _file(path, [_result(0)])
    with h5py.File(path, "a") as h5:  # what a writer killed mid-group leaves behind
        g = h5.create_group("runs/seed_000001")
        g.create_dataset("t", data=np.zeros(3))
        g.attrs["seed"] = 1
    assert traces.completed_seeds(path) == [0]
    assert list(traces.read_traces(path)[1]) == ["seed_000000"]
    with h5py.File(path, "a") as h5:
        traces.write_run(h5, _result(1))  # replaces the half-written group
    assert traces.completed_seeds(path) == [0, 1]


def test_completed_seeds_of_missing_file(tmp_path):
    assert traces.completed_seeds(tmp_path / "nope.h5") == []
    assert not traces.is_readable(tmp_path / "nope.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    assert not traces.is_readable(tmp_path / "junk.h5")


def test_metrics_frame(tmp_path):
    path = tmp_path / "traces.h5"
    results = [_result(2), _result(0)]
    _file(path, results)
    frame = traces.metrics_frame(path)
    assert list(frame["seed"]) == [0, 2]
    assert list(frame.columns[:4]) == ["run_id", "seed", "status", "diverged_time"]
    assert {"IAE_1", "IAE_2", "IAU_1", "IAU_2", "RMSE_1", "RMSE_2"} <= set(frame.columns)
    row = frame.set_index("seed").loc[2]
    assert row["IAE_2"] == results[0]["metrics"]["IAE"][1]


def test_reserved_metric_name_is_rejected(tmp_path):
    bad = _result(0)
    bad["metrics"]["status"] = np.zeros(2)
    with h5py.File(tmp_path / "t.h5", "w") as h5, pytest.raises(ValueError, match="reserved"):
        traces.write_run(h5, bad)


def test_config_hash_ignores_only_result_neutral_keys():
    base = {"sim": {"dt": 0.01, "horizon": 1.0}, "plant": {"K": [[20, 0]]}, "seeds": 1, "n_jobs": 2,
            "batch_size": 64, "overwrite": False, "name": "a"}
    h = traces.config_hash(base)
    same = {**base, "seeds": [4, 5], "n_jobs": 1, "batch_size": 3, "overwrite": True, "name": "b"}
    assert traces.config_hash(same) == h
    assert traces.config_hash({**base, "plant": {"K": [[20.0, 0.0]]}}) == h  # 20 == 20.0
    assert traces.config_hash({**base, "sim": {"dt": 0.01, "horizon": 2.0}}) != h
    assert traces.config_hash(OmegaConf.create(base)) == h


def test_real_run_layout(small_run):
    """The contract of docs/design.md, on a file the runner wrote."""
    path = small_run / "traces.h5"
    with h5py.File(path, "r") as h5:
        cfg = OmegaConf.create(h5.attrs["config"])
        assert cfg.name == "case3" and cfg.hysteresis.enabled
        assert traces.config_hash(OmegaConf.to_container(cfg)) == h5.attrs["config_hash"]
        names = [s.decode() if isinstance(s, bytes) else s for s in h5.attrs["output_names"]]
        m, n = len(names), len(h5.attrs["state_names"])
        assert (m, n) == (2, 4)
        assert list(h5.attrs["seeds"]) == [0, 1]
        T = int(round(h5.attrs["horizon"] / h5.attrs["dt"])) + 1
        assert sorted(h5["runs"]) == ["seed_000000", "seed_000001"]
        for rid, g in h5["runs"].items():
            assert g["t"].shape == (T,)
            for key in ("y", "y_ref", "u", "u_applied"):
                assert g[key].shape == (T, m), key
            for key in ("x", "x_hat"):
                assert g[key].shape == (T, n), key
            assert g.attrs["complete"] and g.attrs["status"] in ("ok", "diverged")
            assert g.attrs["seed"] == int(rid.split("_")[1])
            for key in ("IAE", "IAU"):
                assert g.attrs[key].shape == (m,)
    frame = pd.read_csv(small_run / "metrics.csv")
    pd.testing.assert_frame_equal(frame, traces.metrics_frame(path), check_dtype=False)
