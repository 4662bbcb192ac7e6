"""Structured config schema (Hydra/OmegaConf dataclasses) and its validation.

The schema is the contract between `conf/` and the core: every key a YAML file may set
is declared here with its type, so a wrong type or an unknown key fails at composition
with Hydra's message. `validate(cfg)` then checks the constraints types cannot express
and raises `ConfigError` naming the key, before any work starts.

Paper ambiguities (reports/ERRATA.md) each have a switch; the defaults are our readings.
"""
from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import math


class ConfigError(ValueError):
    """A config value violates a constraint; the message names the key."""

    def __init__(self, key: str, constraint: str):
        super().__init__(f"{key}: {constraint}")
        self.key = key
        self.constraint = constraint

    def __reduce__(self):  # picklable: launchers send a job's error back to the sweep
        return (type(self), (self.key, self.constraint))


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
    lr_offset: float = 0.0  # IT2: theta_l = v - offset, theta_r = v + offset (paper silent; 0 = equal)


@dataclass
class PlantConf:
    name: str = "robot2dof"
    params: Dict[str, float] = field(default_factory=dict)
    x0: List[float] = field(default_factory=lambda: [1.0, 1.0, 0.5, 0.0])
    xhat0: List[float] = field(default_factory=lambda: [1.0, 0.0, 0.5, 0.0])
    gains: GainsConf = field(default_factory=GainsConf)
    theta0: ThetaConf = field(default_factory=ThetaConf)
    # relative parameter uncertainty drawn per run: {param: half-width}, uniform +-
    uncertainty: Dict[str, float] = field(default_factory=dict)
    x0_noise_std: float = 0.0  # initial-state perturbation drawn per run


@dataclass
class DelayConf:
    kind: str = "none"  # none | constant | sinusoidal
    amplitude: float = 0.04  # tau(t) = amplitude * sin(omega t)  (Sec. 5.2)
    omega: float = 1.0
    tau: float = 0.0  # constant delay
    negative: str = "abs"  # abs | clip  (errata 6: tau(t) < 0 half the time)
    channels: List[int] = field(default_factory=lambda: [1])  # 0-based outputs whose drift is delayed (67)


@dataclass
class HysteresisConf:
    enabled: bool = False
    alpha: float = 0.3
    c: float = 1.0
    b1: float = 1.0
    w0: float = 0.0  # initial actuator output omega(0) (errata 7)


@dataclass
class ApproximatorConf:
    kind: str = "it2"  # it2 | type1 | none (for the comparators, which use no fuzzy system)
    centres: List[float] = field(default_factory=lambda: [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0])
    layout: str = "diagonal"  # diagonal | grid
    sigma: float = 2.0
    sigma_is: str = "std"  # std | variance  (the paper says "variance sigma = 2")
    delta: float = 0.5  # uncertain-mean half width (+-0.5 displacement)
    reducer: str = "km"  # km | ekm | eiasc | exhaustive | nie_tan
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
    kind: str = "iait2f"  # iait2f | baseline (our reading of [24]: no u_a, u_s, theta0) | pd | computed_torque | slotine_li
    rho: float = 0.04
    R_scale: float = 2.0  # R = R_scale * rho^2 * I  (Sec. 5.1)
    gamma0: float = 2.0
    gamma1: float = 5.0
    gamma2: float = 15.0
    D1: float = 1.0e3  # projection radius for Theta1 (36); unstated in the paper
    D2: float = 1.0e3  # projection radius for Theta2 (37); unstated in the paper
    Q1_scale: float = 1.0  # Q1 = Q1_scale * I in (13); unstated
    Q2_scale: float = 1.0  # Q2 = Q2_scale * I in (38); unstated
    regularization: str = "tikhonov"  # tikhonov | none  (Remark 3)
    epsilon: float = 1.0e-2  # Tikhonov weight: (G^T G + eps I)^-1 G^T
    nominal: str = "zero"  # zero (Remark 2) | exact (F01 = F, G0 = G)
    g_min: Optional[float] = None  # errata 9b: project G_hat onto {sym(G_hat) >= g_min I}; None: no projection
    feedback: str = "observer"  # observer | state: what a comparator (pd, computed_torque, slotine_li) feeds back
    slotine_li: SlotineLiConf = field(default_factory=SlotineLiConf)
    sliding_mode: SlidingModeConf = field(default_factory=SlidingModeConf)


@dataclass
class ReferenceConf:
    # y_m,i(t) = offset_i + amplitude_i * sin(omega_i t + phase_i)
    amplitude: List[float] = field(default_factory=lambda: [1.0, 1.0])
    omega: List[float] = field(default_factory=lambda: [1.0, 1.0])
    phase: List[float] = field(default_factory=lambda: [0.0, 0.0])
    offset: List[float] = field(default_factory=lambda: [0.0, 0.0])


@dataclass
class DisturbanceConf:
    kind: str = "none"  # none | sinusoids | bandlimited
    amplitude: float = 0.0
    n_components: int = 3  # random-phase sinusoids
    bandwidth: float = 5.0  # rad/s, band-limited Gaussian
    noise_std: float = 0.0  # measurement noise on y


@dataclass
class SimConf:
    dt: float = 0.01
    horizon: float = 20.0
    method: str = "rk4"  # rk4 (control law at every stage) | zoh (control held over the step)
    divergence_bound: float = 1.0e6
    record_every: int = 1


@dataclass
class ErrataConf:
    kc: str = "corrected"  # corrected | printed  (errata 1)
    adapt_sign: str = "derived"  # derived | printed  (errata 2)
    drift_sign: str = "eq64"  # eq64 | eq65  (errata 3)
    metric: str = "integral"  # integral | mean  (errata 8: what Table 1's IAE is)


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
    name: str = "default"
    seeds: Any = 1  # int (count: seeds 0..N-1) or list of ints
    n_jobs: int = 2
    batch_size: int = 64
    overwrite: bool = False


CHOICES = {
    "delay.kind": ("none", "constant", "sinusoidal"),
    "delay.negative": ("abs", "clip"),
    "approximator.kind": ("it2", "type1", "none"),
    "approximator.layout": ("diagonal", "grid"),
    "approximator.sigma_is": ("std", "variance"),
    "approximator.reducer": ("km", "ekm", "eiasc", "exhaustive", "nie_tan"),
    "controller.kind": ("iait2f", "baseline", "pd", "computed_torque", "slotine_li", "sliding_mode"),
    "controller.feedback": ("observer", "state"),
    "controller.regularization": ("tikhonov", "none"),
    "controller.nominal": ("zero", "exact"),
    "disturbance.kind": ("none", "sinusoids", "bandlimited"),
    "sim.method": ("rk4", "zoh"),
    "errata.kc": ("corrected", "printed"),
    "errata.adapt_sign": ("derived", "printed"),
    "errata.drift_sign": ("eq64", "eq65"),
    "errata.metric": ("integral", "mean"),
}

POSITIVE = (
    "sim.dt", "sim.horizon", "sim.divergence_bound", "approximator.sigma", "controller.rho",
    "controller.R_scale",
    "controller.D1", "controller.D2", "controller.Q1_scale", "controller.Q2_scale",
    "hysteresis.alpha", "hysteresis.c", "disturbance.bandwidth",
)
NONNEGATIVE = (
    "approximator.delta", "controller.epsilon", "controller.gamma0", "controller.gamma1", "controller.gamma2", "delay.amplitude", "delay.tau",
    "disturbance.amplitude", "disturbance.noise_std", "plant.x0_noise_std",
)
FINITE = ("hysteresis.b1", "hysteresis.w0", "delay.omega", "plant.theta0.lr_offset")
FINITE_LISTS = ("reference.amplitude", "reference.omega", "reference.phase", "reference.offset")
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


def validate(cfg) -> None:
    """Check every constraint of the schema that types cannot express; raise ConfigError.

    Shape checks that need the plant (gain shapes, x0 length, theta shapes) are done by
    `it2exp.build`, which raises ConfigError too, still before any simulation.
    """
    check_keys(cfg)
    for key, allowed in CHOICES.items():
        value = _get(cfg, key)
        if value not in allowed:
            raise ConfigError(key, f"must be one of {', '.join(allowed)}; got {value!r}")
    for key in POSITIVE:
        value = float(_get(cfg, key))
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(key, f"must be finite and > 0, got {value}")
    for key in NONNEGATIVE:
        value = float(_get(cfg, key))
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(key, f"must be finite and >= 0, got {value}")
    for key in FINITE:
        value = float(_get(cfg, key))
        if not math.isfinite(value):
            raise ConfigError(key, f"must be finite, got {value}")
    for key in FINITE_LISTS:
        values = [float(v) for v in _get(cfg, key)]
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(key, f"must hold finite numbers, got {values}")
    for name, width in dict(_get(cfg, "plant.uncertainty")).items():
        if not (math.isfinite(float(width)) and float(width) >= 0):
            raise ConfigError(f"plant.uncertainty.{name}", f"must be a finite relative half-width >= 0, got {width}")
    if cfg.plant.x0_noise_std >= cfg.sim.divergence_bound:
        raise ConfigError("plant.x0_noise_std", f"must be below sim.divergence_bound={cfg.sim.divergence_bound} "
                          f"(a larger draw starts the run diverged), got {cfg.plant.x0_noise_std}")
    steps = cfg.sim.horizon / cfg.sim.dt
    if round(steps) < 1:
        raise ConfigError("sim.horizon", f"must be at least one step of sim.dt={cfg.sim.dt}, got {cfg.sim.horizon}")
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise ConfigError("sim.horizon", f"must be a whole multiple of sim.dt={cfg.sim.dt}, got {cfg.sim.horizon}")
    if cfg.sim.record_every < 1 or round(steps) % cfg.sim.record_every:
        raise ConfigError("sim.record_every", "must be >= 1 and divide the number of steps")
    if cfg.n_jobs < 1:
        raise ConfigError("n_jobs", f"must be >= 1, got {cfg.n_jobs}")
    if cfg.batch_size < 1:
        raise ConfigError("batch_size", f"must be >= 1, got {cfg.batch_size}")
    seed_count(cfg.seeds)
    m = len(cfg.reference.amplitude)
    for key in ("omega", "phase", "offset"):
        if len(cfg.reference[key] if isinstance(cfg.reference, dict) else getattr(cfg.reference, key)) != m:
            raise ConfigError(f"reference.{key}", f"must have the same length as reference.amplitude ({m})")
    if len(cfg.approximator.centres) < 1:
        raise ConfigError("approximator.centres", "must hold at least one centre")
    if cfg.disturbance.n_components < 1:
        raise ConfigError("disturbance.n_components", "must be >= 1")


def flatten(node, leaf=lambda value: value, prefix="") -> dict:
    """A nested config dict as {"a.b.c": leaf(value)} (lists and scalars are leaves)."""
    if isinstance(node, dict):
        out = {}
        for k, v in node.items():
            out.update(flatten(v, leaf, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: leaf(node)}
