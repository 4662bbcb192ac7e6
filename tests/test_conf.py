"""conf/ states only what differs from the schema, which holds every default.

Oracle: the schema's defaults (it2exp.config), read through OmegaConf.structured. A group
option may also state the key that names the option (``kind``, ``enabled``), so that it
means the same whatever the schema's default is. A controller variant (baseline, errata 9;
baseline_projected, 9b) is checked through composition against the option it reads as.
"""
from __future__ import annotations

import pytest
import yaml
from omegaconf import OmegaConf

from conftest import CONF
from it2exp import config
from it2exp.compose import compose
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


def composed(overrides: list[str]) -> dict:
    return flatten(OmegaConf.to_container(compose(overrides), resolve=True, enum_to_str=True))


# (option, the option it reads as, the keys in which they may differ): errata 9 and 9b
VARIANTS = [("baseline", "iait2f", {"controller.kind"}),
            ("baseline_projected", "baseline", {"controller.g_min", "controller.regularization"})]


@pytest.mark.parametrize("base", [["experiment=case1"], ["experiment=case3"], ["plant=inverted_pendulum"]],
                         ids=lambda base: base[0])
@pytest.mark.parametrize("option,reads_as,keys", VARIANTS, ids=[v[0] for v in VARIANTS])
def test_a_controller_variant_composes_as_the_option_it_reads_as_but_its_own_keys(option, reads_as, keys, base):
    """What the comparison of Table 1 rests on: the baseline runs IAIT2F's gains, design and
    scenario (every other key of the composed config equal), so a gain stated in one file and
    not the other, a broken defaults list or an experiment overriding one of them shows here."""
    mine, other = composed([*base, f"controller={option}"]), composed([*base, f"controller={reads_as}"])
    differ = {k for k in mine.keys() | other.keys() if mine.get(k, object()) != other.get(k, object())}
    assert differ == keys
