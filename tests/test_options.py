"""The option sets (it2exp.options) and the constraints declared on the schema's fields.

Oracles: the option sets and constraints as the schema declares them, read back through
the schema (`option_fields`, `constrained_fields`), and each option's documented meaning.
What must hold: every option of every set composes, builds and is accepted by the engine
(no option is declared without an implementation); a string outside the set is refused at
composition with OmegaConf's message; an untyped config is refused by `validate` in the
one-line shape; every table keyed by an option set covers exactly that set.
"""
from __future__ import annotations

from pathlib import Path

import h5py
import pytest
import yaml
from omegaconf import OmegaConf
from hydra.errors import ConfigCompositionException

from it2exp import options, traces
from it2exp.compiled import engine
from it2exp.control.plugins import CONTROLLERS
from it2exp.compose import compose
from it2exp.config import (AT_LEAST_ONE, AppConfig, FINITE, NONNEGATIVE, POSITIVE, ConfigError, constrained_fields,
                           option_fields, validate)
from it2exp.experiment import check
from it2exp.fuzzy.typereduce import EXACT_METHODS, REDUCERS
from it2exp.plants import Robot2Dof

OPTION_SETS = [value for value in vars(options).values()
               if isinstance(value, type) and issubclass(value, options.Option) and value is not options.Option]
EVERY_OPTION = [(key, member) for key, kind in option_fields().items() for member in kind]
DEFAULT = compose()


def test_every_option_set_is_a_field_of_the_schema():
    assert sorted(kind.__name__ for kind in set(option_fields().values())) == sorted(k.__name__ for k in OPTION_SETS)


@pytest.mark.parametrize("key,member", EVERY_OPTION, ids=[f"{k}={m}" for k, m in EVERY_OPTION])
def test_an_option_reads_back_the_same_from_every_place_a_run_stores_it(key, member, tmp_path):
    """A run stores its config as YAML (OmegaConf writes an enum by its name) in traces.h5 and
    .hydra/, and hashes the resolved container (json sees the str value) to resume; the report
    labels cells with str(). All four must give the string the config was written with: an
    option whose value or str() is not its name would make a resumed run's stored config hash
    differently from the one it is compared with, and would fail to compose again."""
    cfg = DEFAULT.copy()
    OmegaConf.update(cfg, key, member.name, merge=False)  # as an override sets it (composition: below)
    with h5py.File(tmp_path / "t.h5", "w") as h5:
        h5.attrs["config"] = OmegaConf.to_yaml(cfg, resolve=True)
    with h5py.File(tmp_path / "t.h5", "r") as h5:
        stored = yaml.safe_load(h5.attrs["config"])
    assert OmegaConf.select(OmegaConf.create(stored), key) == member.name == f"{member}"
    assert traces.config_hash(OmegaConf.to_container(cfg, resolve=True)) == traces.config_hash(stored)
    again = OmegaConf.merge(OmegaConf.structured(AppConfig), stored)  # the stored config composes again
    assert OmegaConf.select(again, key) is member


# Options that only a comparator takes.
COMPARATOR_OPTIONS = {("approximator.kind", options.ApproximatorKind.none), ("controller.feedback", options.Feedback.state)}


@pytest.mark.parametrize("key,member", EVERY_OPTION, ids=[f"{k}={m}" for k, m in EVERY_OPTION])
def test_every_option_composes_and_is_built(key, member):
    # Case 2 (a sinusoidal delay, so that delay.negative acts); the grid layout on the
    # pendulum with its theta0 left to the defaults, which fit any number of rules
    extra = {"delay.kind": [], "approximator.layout": ["plant=inverted_pendulum", "plant.theta0.f=null",
                                                      "plant.theta0.g=null"]}.get(key, ["experiment=case2"])
    # a comparator takes no fuzzy system (and only a comparator feeds the state back)
    fuzzy = (key, member) not in COMPARATOR_OPTIONS
    extra = extra + ([] if fuzzy else ["controller=pd"])
    cfg = compose([*extra, f"{key}={member}", "sim.horizon=0.1"])
    assert OmegaConf.select(cfg, key) is member
    check(cfg)  # design + the engine's constants: raises for an option without an implementation


@pytest.mark.parametrize("key", sorted(option_fields()))
def test_a_string_outside_the_set_is_refused_at_composition(key):
    allowed = ", ".join(option_fields()[key])
    with pytest.raises(ConfigCompositionException) as info:
        compose([f"{key}=not_an_option"])
    message = str(info.value.__cause__)
    assert f"Invalid value 'not_an_option', expected one of [{allowed}]" in message and key in message


def test_validate_refuses_an_option_outside_the_set_in_an_untyped_config():
    cfg = OmegaConf.create(OmegaConf.to_container(compose(), resolve=True))
    cfg.approximator.kind = "it3"
    with pytest.raises(ConfigError, match=r"^approximator.kind: must be one of it2, type1, none; got 'it3'$") as info:
        validate(cfg)
    assert info.value.key == "approximator.kind"


@pytest.mark.parametrize("key,constraint,bad", [
    ("sim.dt", POSITIVE, 0.0), ("controller.gamma1", NONNEGATIVE, -1.0), ("delay.omega", FINITE, float("inf")),
    ("n_jobs", AT_LEAST_ONE, 0), ("reference.phase", FINITE, [0.0, float("nan")]),
    ("plant.uncertainty", NONNEGATIVE, {"me": -0.1}),
])
def test_a_declared_constraint_is_checked_with_one_message_shape(key, constraint, bad):
    assert constrained_fields()[key] is constraint
    cfg = compose()
    OmegaConf.update(cfg, key, bad, merge=False)
    shown_key, shown = (f"{key}.me", -0.1) if isinstance(bad, dict) else (key, bad)
    with pytest.raises(ConfigError) as info:
        validate(cfg)
    assert (info.value.key, info.value.constraint) == (shown_key, f"must be {constraint.text}, got {shown}")


def test_the_default_config_meets_every_declared_constraint():
    validate(compose())  # the schema's defaults with conf/'s choices


# Every table keyed by an option set covers exactly its set: adding an option without its
# implementation fails here (and at composition of that option, above).
def test_tables_keyed_by_an_option_set_cover_it():
    assert set(REDUCERS) == set(options.Reducer)
    assert set(EXACT_METHODS) == set(options.Reducer) - {options.Reducer.nie_tan}
    assert set(engine.SINUSOIDAL_KERNELS) == set(options.NegativeDelay)
    assert set(engine.LOOP_METHODS) == set(options.Method)
    assert set(Robot2Dof.DRIFT_SIGNS) == set(options.DriftSign)



def test_every_controller_file_names_a_built_in_plug_in():
    """conf/controller/*.yaml and the plug-in table agree: each file's kind is a plug-in,
    each plug-in has a file (a plug-in without one could not be chosen by name)."""
    files = {compose([f"controller={path.stem}"]).controller.kind
             for path in (Path(__file__).parents[1] / "conf" / "controller").glob("*.yaml")}
    assert files == set(CONTROLLERS)


def test_an_unknown_controller_kind_names_the_choices():
    with pytest.raises(ConfigError, match="controller.kind: must be one of iait2f, baseline.*_target_"):
        check(compose(["controller.kind=foo", "approximator=none"]))
