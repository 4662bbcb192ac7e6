"""Compose a config from `conf/` without the command line (tests, notebooks, scripts).

`compose(["experiment=case3", "approximator=type1"])` returns the same resolved config
`it2exp-run experiment=case3 approximator=type1` would run; `config_dirs=["my_study"]`
adds directories of the user's to conf/ (as `it2exp-run --config-dir my_study` does):
their group files (my_study/plant/duffing.yaml, ...) join conf/'s, never replace it.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from hydra import compose as hydra_compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig

from .config import AppConfig

CONF_DIR_ENV = "IT2EXP_CONF_DIR"  # another conf/ directory (or pass --config-dir to add one)
SCHEMA_NAME = "it2exp_schema"  # the name conf/config.yaml's defaults list uses for the schema


def conf_dir() -> Path:
    """The primary config directory: $IT2EXP_CONF_DIR, else `conf/` beside the package."""
    env = os.environ.get(CONF_DIR_ENV)
    return Path(env).resolve() if env else Path(__file__).resolve().parent.parent / "conf"


def register_schema() -> None:
    """Store the structured schema under the name conf/config.yaml's defaults list uses (idempotent)."""
    ConfigStore.instance().store(name=SCHEMA_NAME, node=AppConfig)


def searchpath_override(config_dirs: Sequence[Path | str]) -> list[str]:
    """The override that adds `config_dirs` to Hydra's search path after conf/ (none for none)."""
    if not config_dirs:
        return []
    return ["hydra.searchpath=[" + ",".join(f"file://{Path(d).resolve()}" for d in config_dirs) + "]"]


def compose(overrides: Sequence[str] = (), config_dirs: Sequence[Path | str] = ()) -> DictConfig:
    """The composed config of `overrides` over conf/ plus the user's `config_dirs`."""
    register_schema()
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=[*searchpath_override(config_dirs), *overrides])
