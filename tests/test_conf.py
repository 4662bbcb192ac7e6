"""conf/ states only what differs from the schema, which holds every default.

Oracle: the schema's defaults (it2exp.config), read through OmegaConf.structured. A group
option may also state the key that names the option (``kind``, ``enabled``), so that it
means the same whatever the schema's default is.
"""
from __future__ import annotations

import pytest
import yaml
from omegaconf import OmegaConf

from conftest import CONF
from it2exp import config
from it2exp.config import flatten

SCHEMAS = {"approximator": config.ApproximatorConf, "controller": config.ControllerConf, "delay": config.DelayConf,
           "disturbance": config.DisturbanceConf, "hysteresis": config.HysteresisConf, "reference": config.ReferenceConf,
           "sim": config.SimConf}
SELECTORS = {"kind", "enabled"}
FILES = [(group, path) for group in SCHEMAS for path in sorted((CONF / group).glob("*.yaml"))]


@pytest.mark.parametrize("group,path", FILES, ids=[f"{g}/{p.stem}" for g, p in FILES])
def test_a_group_option_states_only_what_differs_from_the_schema(group, path):
    own = yaml.safe_load(path.read_text()) or {}
    own.pop("defaults", None)
    defaults = flatten(OmegaConf.to_container(OmegaConf.structured(SCHEMAS[group]), enum_to_str=True))
    same = sorted(k for k, v in flatten(own).items() if k not in SELECTORS and defaults.get(k, object()) == v)
    assert not same, f"{path.relative_to(CONF)} restates the schema's default of {same}"


def test_the_primary_config_sets_no_key_of_the_schema():
    own = yaml.safe_load((CONF / "config.yaml").read_text())
    assert set(own) == {"defaults", "hydra"}


def test_baseline_is_iait2f_but_its_kind():
    own = yaml.safe_load((CONF / "controller" / "baseline.yaml").read_text())
    assert own == {"defaults": ["iait2f"], "kind": "baseline"}
