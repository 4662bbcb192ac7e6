"""Structured config schema (Hydra/OmegaConf dataclasses) and its validation.

The schema is the contract between `conf/` and the core, and the one home of every
config default: each key a YAML file may set is declared here with its type, its
default and, where types cannot say it, its constraint (``constrained(default,
POSITIVE)``). The files under `conf/` state only what differs from these defaults (and
the key that names their option, e.g. ``kind: type1``). A wrong type, an unknown key or
an option outside its set (it2exp.options) fails at composition with Hydra's message;
`validate(cfg)` then checks the declared constraints and those between keys and raises
`ConfigError` naming the key, before any work starts.

Paper ambiguities (reports/ERRATA.md) each have a switch; the defaults are our readings.
"""
from __future__ import annotations

import dataclasses
import difflib
import enum
import functools
import math
import typing
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional

from omegaconf import MISSING

from .options import (AdaptSign, ApproximatorKind, DelayKind, DisturbanceKind, DriftSign,
                      Feedback, KcReading, Layout, Method, MetricReading, NegativeDelay, Nominal, Reducer,
                      Regularization, SigmaConvention)


class ConfigError(ValueError):
    """A config value violates a constraint; the message names the key."""

    def __init__(self, key: str, constraint: str):
        super().__init__(f"{key}: {constraint}")
        self.key = key
        self.constraint = constraint

    def __reduce__(self):  # picklable: launchers send a job's error back to the sweep
        return (type(self), (self.key, self.constraint))


@dataclass(frozen=True)
class Constraint:
    """What a number must be: `holds(value)`, and the words for it in the error message
    (``<key>: must be <text>, got <value>``)."""

    text: str
    holds: Callable[[float], bool]


POSITIVE = Constraint("finite and > 0", lambda v: math.isfinite(v) and v > 0)
NONNEGATIVE = Constraint("finite and >= 0", lambda v: math.isfinite(v) and v >= 0)
FINITE = Constraint("finite", math.isfinite)
AT_LEAST_ONE = Constraint(">= 1", lambda v: v >= 1)

_CONSTRAINT = "constraint"  # the field metadata key


def constrained(default, constraint: Constraint):
    """A schema field with its default and the constraint its value must meet; for a list
    or a mapping, every element (every value) must meet it."""
    metadata = {_CONSTRAINT: constraint}
    if isinstance(default, (list, dict)):
        return field(default_factory=functools.partial(type(default), default), metadata=metadata)
    return field(default=default, metadata=metadata)


# Matrices are nested lists of Any: OmegaConf 2.3 cannot merge an int into a nested
# List[List[float]] ("Value 20 (int) is incompatible"); it2exp.experiment checks that
# they are numeric, finite and of the plant's shape.
@dataclass
class GainsConf:
    # K_C, K_O are (n, m) as in (13), (29). Either matrices or per-channel poles.
    K_C: Optional[List[List[Any]]] = None
    K_O: Optional[List[List[Any]]] = None
    controller_poles: Optional[List[List[Any]]] = None  # per channel, r_i poles each
    observer_poles: Optional[List[List[Any]]] = None
    K_C_printed: Optional[List[List[Any]]] = None  # the matrix as printed (errata.kc=printed)


@dataclass
class ThetaConf:
    # Initial consequents: f (m, M), g (m, m, M). None -> f all ones, G diagonal ones.
    f: Optional[List[List[Any]]] = None
    g: Optional[List[List[List[Any]]]] = None
    # IT2: theta_l = v - offset, theta_r = v + offset (paper silent; 0 = equal)
    lr_offset: float = constrained(0.0, FINITE)


@dataclass
class PlantConf:
    # What is particular to a plant (its name, parameters, initial states, gains and
    # theta0) has no schema default: each conf/plant/<name>.yaml states it.
    name: str = MISSING  # a built-in plant (it2exp.plants.PLANTS), or the name of yours
    # a plant of yours: the class (a subclass of it2exp.plants.Plant), e.g. my_study.duffing.Duffing
    _target_: Optional[str] = None
    params: Dict[str, float] = field(default_factory=dict)  # over the plant class's DEFAULTS
    x0: List[float] = MISSING
    xhat0: List[float] = MISSING
    gains: GainsConf = field(default_factory=GainsConf)
    theta0: ThetaConf = field(default_factory=ThetaConf)
    # relative parameter uncertainty drawn per run: {param: half-width}, uniform +-
    uncertainty: Dict[str, float] = constrained({}, NONNEGATIVE)
    x0_noise_std: float = constrained(0.0, NONNEGATIVE)  # initial-state perturbation drawn per run


@dataclass
class DelayConf:
    kind: DelayKind = DelayKind.none
    amplitude: float = constrained(0.04, NONNEGATIVE)  # tau(t) = amplitude * sin(omega t)  (Sec. 5.2)
    omega: float = constrained(1.0, FINITE)
    tau: float = constrained(0.0, NONNEGATIVE)  # constant delay
    negative: NegativeDelay = NegativeDelay.abs  # errata 6: tau(t) < 0 half the time
    channels: List[int] = field(default_factory=lambda: [1])  # 0-based outputs whose drift is delayed: f_2 in (67)


@dataclass
class HysteresisConf:
    # Sec. 5.3's backlash (4)-(6): alpha = 0.3, c = 1, B1 = 1. c = B1 violates c > B1 of
    # Remark 1 (errata 7).
    enabled: bool = False
    alpha: float = constrained(0.3, POSITIVE)
    c: float = constrained(1.0, POSITIVE)
    b1: float = constrained(1.0, FINITE)
    w0: float = constrained(0.0, FINITE)  # initial actuator output omega(0) (errata 7)


@dataclass
class ApproximatorConf:
    # Sec. 5.1: 7 rules, Gaussian sets with uncertain mean (centre -/+ delta), sigma = 2.
    kind: ApproximatorKind = ApproximatorKind.it2
    # not given in the paper (errata 8a)
    centres: List[float] = field(default_factory=lambda: [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0])
    layout: Layout = Layout.diagonal
    sigma: float = constrained(2.0, POSITIVE)
    sigma_is: SigmaConvention = SigmaConvention.std  # the paper says "variance sigma = 2" (errata 8b)
    delta: float = constrained(0.5, NONNEGATIVE)  # uncertain-mean half width (+-0.5 displacement)
    reducer: Reducer = Reducer.km
    half: bool = True  # the 1/2 of (24) in the regressor (vs (25)-(26) without it)


@dataclass
class SlotineLiConf:
    # Slotine & Li, Applied Nonlinear Control (1991), Sect. 9.2: s = dq~ + Lambda q~,
    # u = Y a_hat - K_D s, a_hat' = -Gamma Y^T s. Lambda, K_D per joint, Gamma per parameter
    # (a_1 ... a_4 of (64), then the vertical arm's 3 gravity parameters); one value is
    # used for all. Lambda, K_D slow enough for the linear differentiator's velocities.
    Lambda: List[float] = field(default_factory=lambda: [2.0])
    K_D: List[float] = field(default_factory=lambda: [5.0])
    Gamma: List[float] = field(default_factory=lambda: [2.0])
    a_hat0: Optional[List[float]] = None  # initial estimates; None: all 0 (nothing known)


@dataclass
class SlidingModeConf:
    # Slotine & Li (1991), Sect. 7.2, without a model: s = dq~ + Lambda q~,
    # u = -K_D s - K sat(s / phi); one value each, or one per joint. K = 5 trades the
    # boundary-layer guarantee (K above |M q_r'' + C q_r'|, about 10 here) for less chatter
    # on the linear differentiator's velocities (K = 20 doubles IAU on joint 2).
    Lambda: List[float] = field(default_factory=lambda: [2.0])
    K_D: List[float] = field(default_factory=lambda: [5.0])
    K: List[float] = field(default_factory=lambda: [5.0])
    phi: List[float] = field(default_factory=lambda: [0.5])


@dataclass
class ControllerConf:
    # Sec. 5.1's gains: R = 2 rho^2 I, rho = 0.04, gamma0 = 2, gamma1 = 5, gamma2 = 15.
    kind: str = "iait2f"  # a built-in controller (it2exp.control.plugins.CONTROLLERS), or the name of yours
    # a controller of yours: the class (a subclass of it2exp.control.plugins.ControllerPlugin)
    _target_: Optional[str] = None
    params: Dict[str, Any] = field(default_factory=dict)  # a controller plug-in's own Params
    rho: float = constrained(0.04, POSITIVE)
    R_scale: float = constrained(2.0, POSITIVE)  # R = R_scale * rho^2 * I
    gamma0: float = constrained(2.0, NONNEGATIVE)
    gamma1: float = constrained(5.0, NONNEGATIVE)
    gamma2: float = constrained(15.0, NONNEGATIVE)
    D1: float = constrained(1.0e3, POSITIVE)  # projection radius for Theta1 (36); unstated in the paper
    D2: float = constrained(1.0e3, POSITIVE)  # projection radius for Theta2 (37); unstated in the paper
    Q1_scale: float = constrained(1.0, POSITIVE)  # Q1 = Q1_scale * I in (13); unstated
    Q2_scale: float = constrained(1.0, POSITIVE)  # Q2 = Q2_scale * I in (38); unstated
    regularization: Regularization = Regularization.tikhonov  # Remark 3
    epsilon: float = constrained(1.0e-2, NONNEGATIVE)  # Tikhonov weight: (G^T G + eps I)^-1 G^T
    nominal: Nominal = Nominal.zero  # Remark 2
    g_min: Optional[float] = None  # errata 9b: project G_hat onto {sym(G_hat) >= g_min I}; None: no projection
    feedback: Feedback = Feedback.observer  # what a comparator (pd, computed_torque, slotine_li, sliding_mode) feeds back
    slotine_li: SlotineLiConf = field(default_factory=SlotineLiConf)
    sliding_mode: SlidingModeConf = field(default_factory=SlidingModeConf)


@dataclass
class ReferenceConf:
    # y_m,i(t) = offset_i + amplitude_i * sin(omega_i t + phase_i); y_m = [sin t, sin t] (Sec. 5.1)
    amplitude: List[float] = constrained([1.0, 1.0], FINITE)
    omega: List[float] = constrained([1.0, 1.0], FINITE)
    phase: List[float] = constrained([0.0, 0.0], FINITE)
    offset: List[float] = constrained([0.0, 0.0], FINITE)


@dataclass
class DisturbanceConf:
    # d(t) of (1); the paper does not state its d (errata 8)
    kind: DisturbanceKind = DisturbanceKind.none
    amplitude: float = constrained(0.0, NONNEGATIVE)
    n_components: int = constrained(3, AT_LEAST_ONE)  # random-phase sinusoids
    bandwidth: float = constrained(5.0, POSITIVE)  # rad/s, band-limited Gaussian
    noise_std: float = constrained(0.0, NONNEGATIVE)  # measurement noise on y


@dataclass
class SimConf:
    # A fixed step of 0.01 s (Sec. 5); the horizon is not stated (errata 8), 20 s shows the figures.
    dt: float = constrained(0.01, POSITIVE)
    horizon: float = constrained(20.0, POSITIVE)
    # rk4 evaluates the control law at every stage (a continuous-time controller); zoh holds
    # it over each step (which destabilizes the high-gain loop)
    method: Method = Method.rk4
    divergence_bound: float = constrained(1.0e6, POSITIVE)
    record_every: int = constrained(1, AT_LEAST_ONE)  # and it must divide the number of steps


@dataclass
class ErrataConf:
    kc: KcReading = KcReading.corrected  # errata 1
    adapt_sign: AdaptSign = AdaptSign.derived  # errata 2
    drift_sign: DriftSign = DriftSign.eq64  # errata 3
    metric: MetricReading = MetricReading.integral  # errata 8: what Table 1's IAE is


@dataclass
class AppConfig:
    plant: PlantConf = field(default_factory=PlantConf)
    delay: DelayConf = field(default_factory=DelayConf)
    hysteresis: HysteresisConf = field(default_factory=HysteresisConf)
    approximator: ApproximatorConf = field(default_factory=ApproximatorConf)
    controller: ControllerConf = field(default_factory=ControllerConf)
    reference: ReferenceConf = field(default_factory=ReferenceConf)
    disturbance: DisturbanceConf = field(default_factory=DisturbanceConf)
    sim: SimConf = field(default_factory=SimConf)
    errata: ErrataConf = field(default_factory=ErrataConf)
    # None of the keys below changes a result; they are left out of the config hash that
    # guards an output directory (it2exp.traces.HASH_IGNORED_KEYS).
    name: str = "default"  # the study: the first level of the output directory; experiment files set it
    seeds: Any = 1  # an int N means seeds 0..N-1; a list means exactly those seeds, e.g. seeds=[3,7]
    # Workers (threads of the it2exp-run process: the engine releases the GIL); a single
    # batch, or n_jobs=1, runs in this process.
    n_jobs: int = constrained(2, AT_LEAST_ONE)
    batch_size: int = constrained(64, AT_LEAST_ONE)  # runs per batched simulator call
    overwrite: bool = False  # replace a traces.h5 written with a different config in the output directory


# Seeds are stored as int64 (the `seeds` root attribute and each run's `seed`).
MAX_SEED = 2**63 - 1


def _get(cfg, dotted: str):
    node = cfg
    for part in dotted.split("."):
        node = node[part] if isinstance(node, dict) else getattr(node, part)
    return node


def _seed_error(seeds):
    return ConfigError("seeds", f"must be an integer count >= 1 or a list of integers, got {seeds!r}")


def seed_count(seeds) -> int:
    """How many runs `seeds` asks for, checked as `seed_list` does but without building the
    list (a count of 10**9 must be refused by the size estimate, not by a MemoryError)."""
    if isinstance(seeds, (bool, str, bytes)) or seeds is None:
        raise _seed_error(seeds)
    if isinstance(seeds, int):
        if seeds < 1:
            raise ConfigError("seeds", f"count must be >= 1, got {seeds}")
        if seeds - 1 > MAX_SEED:
            raise ConfigError("seeds", f"count must be at most 2**63 (seeds are stored as int64), got {seeds}")
        return seeds
    return len(seed_list(seeds))


def seed_list(seeds) -> List[int]:
    """The run seeds: an int N means seeds 0..N-1; a list is taken as given."""
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        return list(range(seed_count(seeds)))
    if isinstance(seeds, (bool, str, bytes)) or seeds is None:
        raise _seed_error(seeds)
    if _is_mapping(seeds):  # iterating a mapping would give its keys: `seeds={a:1}` is not ['a']
        raise _seed_error(dict(seeds))
    try:
        values = list(seeds)
    except TypeError:
        raise _seed_error(seeds) from None
    if not values or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in values):
        raise ConfigError("seeds", f"a list must hold non-negative integers and not be empty, got {values!r}")
    if max(values) > MAX_SEED:
        raise ConfigError("seeds", f"must be at most 2**63-1 (seeds are stored as int64), got {max(values)}")
    if len(set(values)) != len(values):
        raise ConfigError("seeds", "a list must not repeat a seed")
    return values


def _is_mapping(node) -> bool:
    return isinstance(node, dict) or hasattr(node, "keys")


def check_keys(cfg, schema=None, prefix: str = "") -> None:
    """Refuse a key the schema does not declare. Hydra refuses `foo=1` itself but adds
    `+foo=1` (and `+sim.dtt=0.5`) to the config, where nothing would ever read it."""
    schema = AppConfig if schema is None else schema
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for key in list(cfg.keys()):
        if key not in fields:
            close = difflib.get_close_matches(str(key), fields, n=1)
            hint = f"; did you mean {prefix}{close[0]}?" if close else ""
            raise ConfigError(f"{prefix}{key}", f"is not a key of the schema (it2exp.config.{schema.__name__}){hint}")
        kind = fields[key].default_factory if fields[key].default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(kind) and _is_mapping(cfg[key]):
            check_keys(cfg[key], kind, f"{prefix}{key}.")


def _schema_leaves(schema=AppConfig, prefix: str = ""):
    """(dotted key, field type, dataclasses.Field) of every non-dataclass field of `schema`."""
    hints = typing.get_type_hints(schema)
    for f in dataclasses.fields(schema):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            yield from _schema_leaves(kind, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", kind, f


@functools.lru_cache(maxsize=None)
def option_fields() -> Dict[str, type]:
    """{dotted key: its option set (an it2exp.options enum)} for every option of the schema."""
    return {key: kind for key, kind, _ in _schema_leaves() if isinstance(kind, type) and issubclass(kind, enum.Enum)}


@functools.lru_cache(maxsize=None)
def constrained_fields() -> Dict[str, Constraint]:
    """{dotted key: its Constraint} for every field declared with `constrained`."""
    return {key: f.metadata[_CONSTRAINT] for key, _, f in _schema_leaves() if _CONSTRAINT in f.metadata}


def _check_constraint(key: str, value, constraint: Constraint) -> None:
    if _is_mapping(value):  # each value under its own key: plant.uncertainty.m1
        for name, element in dict(value).items():
            _check_constraint(f"{key}.{name}", element, constraint)
        return
    sequence = hasattr(value, "__len__") and not isinstance(value, (str, bytes))
    elements = list(value) if sequence else [value]
    try:
        ok = all(constraint.holds(float(v)) for v in elements)
    except (TypeError, ValueError):  # not a number (a plain dict is not type-checked by OmegaConf)
        ok = False
    if not ok:
        raise ConfigError(key, f"must be {constraint.text}, got {elements if sequence else value}")


def _leaves(value):
    """The numbers of a (nested) list, or of a scalar."""
    if hasattr(value, "__len__") and not isinstance(value, (str, bytes)) and not _is_mapping(value):
        for element in value:
            yield from _leaves(element)
    elif value is not None:
        yield value


def _check_start_inside_bound(cfg) -> None:
    """The initial states inside sim.divergence_bound: the loop checks every entry of its
    state (x, x_hat, the consequents Theta) against it after each step, so one that starts
    beyond it marks every run diverged at t = dt."""
    bound = cfg.sim.divergence_bound
    for key in ("plant.x0", "plant.xhat0", "plant.theta0.f", "plant.theta0.g"):
        try:
            values = [abs(float(v)) for v in _leaves(_get(cfg, key))]
        except (TypeError, ValueError):
            continue  # not numbers: it2exp.experiment names the key and the shape
        if not all(map(math.isfinite, values)):
            continue  # it2exp.experiment refuses them as not finite
        largest = max(values, default=0.0)
        if largest >= bound:
            raise ConfigError(key, f"must lie inside sim.divergence_bound={bound} (a state that starts "
                              f"beyond it diverges at t = dt), got max |{key.rsplit('.', 1)[-1]}| = {largest}")


def validate(cfg) -> None:
    """Check every constraint of the schema that types cannot express; raise ConfigError.

    The option sets and the constraints declared on the fields are checked first (a
    composed config has its options checked by OmegaConf already; an untyped one, made by
    OmegaConf.create, has not),
    then the constraints between keys. Shape checks that need the plant (gain shapes, x0
    length, theta shapes) are done by `it2exp.build`, which raises ConfigError too, still
    before any simulation.
    """
    check_keys(cfg)
    for key, options in option_fields().items():
        value = _get(cfg, key)
        if value not in {option.value for option in options}:
            raise ConfigError(key, f"must be one of {', '.join(options)}; got {value!r}")
    for key, constraint in constrained_fields().items():
        _check_constraint(key, _get(cfg, key), constraint)
    _check_start_inside_bound(cfg)
    if cfg.plant.x0_noise_std >= cfg.sim.divergence_bound:
        raise ConfigError("plant.x0_noise_std", f"must be below sim.divergence_bound={cfg.sim.divergence_bound} "
                          f"(a larger draw starts the run diverged), got {cfg.plant.x0_noise_std}")
    steps = cfg.sim.horizon / cfg.sim.dt
    if round(steps) < 1:
        raise ConfigError("sim.horizon", f"must be at least one step of sim.dt={cfg.sim.dt}, got {cfg.sim.horizon}")
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise ConfigError("sim.horizon", f"must be a whole multiple of sim.dt={cfg.sim.dt}, got {cfg.sim.horizon}")
    if round(steps) % cfg.sim.record_every:
        raise ConfigError("sim.record_every", f"must divide the number of steps ({round(steps)}), got {cfg.sim.record_every}")
    seed_count(cfg.seeds)
    m = len(cfg.reference.amplitude)
    for key in ("omega", "phase", "offset"):
        if len(cfg.reference[key] if isinstance(cfg.reference, dict) else getattr(cfg.reference, key)) != m:
            raise ConfigError(f"reference.{key}", f"must have the same length as reference.amplitude ({m})")
    if len(cfg.approximator.centres) < 1:
        raise ConfigError("approximator.centres", "must hold at least one centre")


def flatten(node, leaf=lambda value: value, prefix="") -> dict:
    """A nested config dict as {"a.b.c": leaf(value)} (lists and scalars are leaves)."""
    if isinstance(node, dict):
        out = {}
        for k, v in node.items():
            out.update(flatten(v, leaf, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: leaf(node)}
