"""The Python API, for a notebook or a script: compose, simulate, get pandas frames back.

    >>> from it2exp import api
    >>> runs = api.simulate(["experiment=case3", "sim.horizon=2"], seeds=[0, 1])
    >>> runs.metrics          # one row per run: seed, status, diverged_time, IAE_1, ...
    >>> runs.traces           # long: seed, t, quantity, channel, unit, value

`simulate` checks the config as `it2exp-run` does before it simulates anything (one
`ConfigError` naming the key) and runs the same engine, so its numbers are those
`it2exp-run` writes to metrics.csv and traces.h5, bit for bit: a run's result depends on
its seed and the config only, not on the batch. User config directories are added to
conf/, as `it2exp-run --config-dir` adds them.

The traces come as a long DataFrame rather than an xarray Dataset: pandas is already a
dependency of the pipeline, the quantities have different channels (y and u have m, x and
x̂ have n) that a long frame holds without padding, and a long frame is what groupby,
pivot_table and plotting libraries take (``runs.traces.query("quantity == 'y'")``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from omegaconf import DictConfig, ListConfig, OmegaConf

from .compose import compose as _compose
from .config import seed_list, validate
from .metrics import metric_column


def compose(overrides: Sequence[str] = (), config_dirs: Sequence[Path | str] = ()) -> DictConfig:
    """The config `it2exp-run [--config-dir D ...] OVERRIDE ...` would run."""
    return _compose(overrides, config_dirs)


@dataclass(frozen=True)
class Runs:
    """The runs of one config: `metrics` (one row per run), `traces` (long) and the config."""

    config: DictConfig
    metrics: pd.DataFrame
    traces: pd.DataFrame


# The recorded quantities, each with the names and units of its channels (from the plant).
def _channels(plant) -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
    states, outputs, inputs = ((plant.state_names, plant.state_units), (plant.output_names, plant.output_units),
                               (plant.input_names, plant.input_units))
    return {"y": outputs, "y_ref": outputs, "u": inputs, "u_applied": inputs, "x": states, "x_hat": states,
            "theta0_hat": (("theta0_hat",), ("",)), "theta1_norm": (("theta1_norm",), ("",)),
            "theta2_norm": (("theta2_norm",), ("",))}


def _long(result: dict, plant) -> pd.DataFrame:
    t = result["datasets"]["t"]
    frames = []
    for quantity, (names, units) in _channels(plant).items():
        values = np.asarray(result["datasets"][quantity]).reshape(len(t), -1)
        for j, (name, unit) in enumerate(zip(names, units)):
            frames.append(pd.DataFrame({"seed": result["seed"], "t": t, "quantity": quantity, "channel": name,
                                        "unit": unit, "value": values[:, j]}))
    return pd.concat(frames, ignore_index=True)


def simulate(config: DictConfig | Sequence[str] = (), seeds: int | Sequence[int] | None = None,
             config_dirs: Sequence[Path | str] = (), traces: bool = True) -> Runs:
    """Simulate the runs of `config` (a composed config, or overrides to compose with the
    user's `config_dirs`) for `seeds` (an int N: 0 … N − 1; a list: those; None: the
    config's own ``seeds``). traces=False skips the long traces frame."""
    from .experiment import batch_results, batch_inputs, check, check_draws, design
    from .compiled import simulate as engine
    from .runner import batches

    cfg = config if isinstance(config, DictConfig) else compose(list(config), config_dirs)
    validate(cfg)
    chosen = cfg.seeds if seeds is None else seeds
    chosen = seed_list(OmegaConf.to_container(chosen) if isinstance(chosen, ListConfig) else chosen)
    check(cfg)
    check_draws(cfg, chosen)
    d = design(cfg)
    results = []
    for batch in batches(chosen, int(cfg.batch_size)):  # the runner's batches: the same numbers
        results += batch_results(batch, engine(*batch_inputs(cfg, d, batch)))
    rows = []
    for r in results:
        row = {"seed": r["seed"], "status": r["status"], "diverged_time": r["diverged_time"]}
        for name, values in r["metrics"].items():
            for i, value in enumerate(np.atleast_1d(values), start=1):
                row[metric_column(name, i)] = float(value)
        rows.append(row)
    frame = pd.concat([_long(r, d.plant) for r in results], ignore_index=True) if traces else pd.DataFrame()
    return Runs(cfg, pd.DataFrame(rows), frame)


__all__ = ["Runs", "compose", "simulate"]
