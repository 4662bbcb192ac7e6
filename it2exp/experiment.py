"""From a validated config to core objects and back to per-run results.

This is the one place that knows both the config schema and the core constructors.
`check(cfg)` does all validation without simulating; `run_batch(cfg, seeds)` simulates
a batch of seeds in lockstep. A run's random streams come from
`numpy.random.SeedSequence(seed)` alone, so its result never depends on the batch.
"""
from __future__ import annotations

import inspect
import math
import os
from dataclasses import dataclass

import numpy as np

from .config import ConfigError, validate
from .control.design import (check_hurwitz, controller_gain_from_poles, lyapunov,
                             observer_gain_from_poles, observer_riccati, rk4_amplification,
                             spr_residual)
from .control.iait2f import Controller
from .delay import ConstantDelay, NoDelay, SinusoidalDelay
from .metrics import tracking_metrics
from hydra.utils import get_class

from .control.parts import get as _get, matrix as _matrix
from .control.plugins import CONTROLLERS, ControllerPlugin
from .options import (AdaptSign, ApproximatorKind, DelayKind, DisturbanceKind, DriftSign, Feedback, KcReading,
                      Method, Nominal, Regularization)
from .plants import PLANTS, Plant, canonical_form
from .sim import Backlash, Reference, Result, Scenario, Settings

# Streams spawned from each run's SeedSequence, by purpose (order fixed forever).
_STREAMS = ("plant", "x0", "disturbance", "noise")


@dataclass(frozen=True)
class Design:
    """Everything of a config that does not depend on the seed."""

    plant: object
    controller: Controller
    Theta0: np.ndarray  # (K, p)
    x0: np.ndarray  # (n,)
    x_hat0: np.ndarray  # (n,)
    reference: Reference
    delay: object
    delayed_channels: tuple
    backlash: Backlash | None
    settings: Settings
    report: dict  # design facts for the traces file (eigenvalues, residuals)


def _target(node, key: str, registry: dict, base: type, what: str):
    """The plug-in class of a plant or controller config node: its ``_target_`` (a class the
    user's module defines, 'package.module.Class'), else the built-in one of its name."""
    target = _get(node, "_target_")
    if target is None:
        name = node[key]
        if name not in registry:
            raise ConfigError(f"{what}.{key}", f"must be one of {', '.join(registry)}, or name a class of "
                              f"yours with {what}._target_ (docs/extending.md); got {name!r}")
        return registry[name]
    try:
        cls = get_class(str(target))
    except Exception as exc:  # Hydra wraps the import error; its first line names the cause
        cause = exc.__cause__ or exc
        raise ConfigError(f"{what}._target_", f"cannot import {target!r}: {type(cause).__name__}: "
                          f"{str(cause).splitlines()[0] if str(cause) else ''} (is its module's directory "
                          "on PYTHONPATH?)") from None
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise ConfigError(f"{what}._target_", f"{target!r} must be a subclass of {base.__module__}.{base.__qualname__}")
    return cls


def plant_class(cfg) -> type:
    """The plant plug-in of `cfg` (plant._target_, or the built-in plant.name)."""
    return _target(cfg.plant, "name", PLANTS, Plant, "plant")


def controller_plugin(cfg) -> ControllerPlugin:
    """The controller plug-in of `cfg` (controller._target_, or the built-in controller.kind)."""
    return _target(cfg.controller, "kind", CONTROLLERS, ControllerPlugin, "controller")()


def _plant(cfg):
    cls = plant_class(cfg)
    options = {}
    if "drift_sign" in inspect.signature(cls.__init__).parameters:
        options["drift_sign"] = cfg.errata.drift_sign
    elif cfg.errata.drift_sign != DriftSign.eq64:
        raise ConfigError("errata.drift_sign", f"plant {cfg.plant.name} has no printed (65) reading; use eq64")
    try:
        return cls(**options, **dict(cfg.plant.params))
    except ValueError as exc:  # a parameter, or the definition itself (Plant.validate)
        key = "plant.params" if "drift_and_gain" not in str(exc) else "plant._target_" if _get(cfg.plant, "_target_") else "plant.name"
        raise ConfigError(key, str(exc)) from None


def _gain(cfg, key: str, poles_key: str, from_poles, plant) -> np.ndarray:
    gains = cfg.plant.gains
    shape = (plant.n, plant.m)
    if key == "K_C" and cfg.errata.kc == KcReading.printed:
        if _get(gains, "K_C_printed") is None:
            raise ConfigError("plant.gains.K_C_printed", f"errata.kc=printed needs the printed K_C of plant {plant.name}")
        return _matrix("plant.gains.K_C_printed", _get(gains, "K_C_printed"), shape)
    if _get(gains, key) is not None:
        if _get(gains, poles_key) is not None:
            raise ConfigError(f"plant.gains.{poles_key}", f"plant {plant.name} gives {key} too; give one of them "
                              f"(e.g. plant.gains.{key}=null plant.gains.{poles_key}=...)")
        return _matrix(f"plant.gains.{key}", _get(gains, key), shape)
    if _get(gains, poles_key) is not None:
        try:
            return from_poles(plant.relative_degrees, [list(p) for p in _get(gains, poles_key)])
        except ValueError as exc:
            raise ConfigError(f"plant.gains.{poles_key}", f"plant {plant.name}: {exc}") from None
    raise ConfigError(f"plant.gains.{key}", f"plant {plant.name} gives neither {key} nor {poles_key}")


def _law_parts(cfg, plant, plugin: ControllerPlugin) -> tuple:
    """The approximator, the initial adaptive state Θ(0) (K, p), the gains and the params of
    the controller plug-in, after the checks every plug-in gets."""
    c, kind = cfg.controller, cfg.controller.kind
    if plugin.fuzzy == (cfg.approximator.kind == ApproximatorKind.none):
        need = "approximator=it2 or type1" if plugin.fuzzy else "approximator=none (conf/controller/%s.yaml selects it)" % kind
        raise ConfigError("approximator.kind", f"controller {kind} needs {need}, got {cfg.approximator.kind}")
    if c.feedback != Feedback.observer and plugin.output_feedback:
        raise ConfigError("controller.feedback", f"must be observer for controller {kind} (output feedback by design)")
    if c.g_min is not None and not plugin.fuzzy:
        raise ConfigError("controller.g_min", f"projects the fuzzy G_hat; controller {kind} has none (use null)")
    plugin.check(cfg, plant)
    approximator, Theta0 = plugin.initial_state(cfg, plant)
    return approximator, Theta0, plugin.gains(cfg, plant, Theta0.size), plugin.params(cfg)


def _delay(cfg):
    d = cfg.delay
    if d.kind == DelayKind.none:
        return NoDelay()
    if d.kind == DelayKind.constant:
        return ConstantDelay(d.tau)
    return SinusoidalDelay(d.amplitude, d.omega, negative=d.negative)


def design(cfg) -> Design:
    """Validate `cfg` and build its seed-independent objects; ConfigError names the key."""
    validate(cfg)
    plant = _plant(cfg)
    n, m = plant.n, plant.m
    A, B, C = canonical_form(plant.relative_degrees)
    for key in ("x0", "xhat0"):
        value = np.asarray(list(cfg.plant[key]), dtype=float)
        if value.shape != (n,):
            raise ConfigError(f"plant.{key}", f"plant {plant.name} needs {n} initial states, got {value.shape[0]}")
        if not np.all(np.isfinite(value)):
            raise ConfigError(f"plant.{key}", f"must be finite, got {value.tolist()}")
    try:  # F, G finite, assigned and G invertible where the run starts (Assumption 1)
        plant.check_state(np.asarray(list(cfg.plant.x0), dtype=float)[None], "x(0) (plant.x0)")
    except ValueError as exc:
        raise ConfigError("plant.x0", str(exc)) from None
    K_C = _gain(cfg, "K_C", "controller_poles", controller_gain_from_poles, plant)
    K_O = _gain(cfg, "K_O", "observer_poles", observer_gain_from_poles, plant)
    c = cfg.controller
    plugin = controller_plugin(cfg)
    fuzzy, reads_K_C = plugin.fuzzy, plugin.reads_K_C
    # a law that reads K_C has the error dynamics A − B K_Cᵀ: the printed K_C runs only under
    # the fuzzy law (errata 1), and a law that does not read K_C may have any
    try:
        eig_c = check_hurwitz("A - B K_C^T (plant.gains.K_C)", A - B @ K_C.T,
                              allow_unstable=not reads_K_C or (fuzzy and cfg.errata.kc == KcReading.printed))
        eig_o = check_hurwitz("A - K_O C^T (plant.gains.K_O)", A - K_O @ C.T)
    except ValueError as exc:
        raise ConfigError("plant.gains", str(exc) if fuzzy else f"controller {c.kind}: {exc}") from None
    P1 = lyapunov(A - B @ K_C.T, c.Q1_scale * np.eye(n))  # (13)
    R = c.R_scale * c.rho**2 * np.eye(m)
    P2 = observer_riccati(A - K_O @ C.T, C, c.Q2_scale * np.eye(n), R, c.rho)  # (38)
    approximator, Theta0, gains, params = _law_parts(cfg, plant, plugin)
    nominal = c.nominal == Nominal.exact or plugin.nominal
    controller = Controller(
        A=A, B=B, C=C, K_C=K_C, K_O=K_O, P1=P1.P, R_inv=np.linalg.inv(R),
        gamma0=c.gamma0, gamma1=c.gamma1, gamma2=c.gamma2, D1=c.D1, D2=c.D2,
        adapt_sign=1.0 if cfg.errata.adapt_sign == AdaptSign.derived else -1.0,
        kind=c.kind, law=plugin.law, fuzzy=fuzzy, compensators=plugin.compensators,
        epsilon=c.epsilon if c.regularization == Regularization.tikhonov else None,
        approximator=approximator, nominal=plant if nominal else None,
        g_min=0.0 if c.g_min is None else float(c.g_min), state_feedback=c.feedback == Feedback.state, gains=gains,
        params=params,
    )
    x_hat0 = np.asarray(list(cfg.plant.xhat0), dtype=float)
    if fuzzy and not controller.epsilon and not controller.g_min:  # the plain inverse of an unprojected Ĝ
        _, G_hat, _, _ = controller.approximations(x_hat0[None], Theta0[None])
        cond = np.linalg.cond(G_hat[0])
        if not math.isfinite(cond) or cond > 1e12:
            if controller.epsilon is None:
                raise ConfigError("controller.regularization",
                                  f"G_hat + G0 is singular at x_hat(0) (condition number {cond:.3g}); use tikhonov")
            raise ConfigError("controller.epsilon",
                              f"0 leaves G_hat + G0 unregularized, and it is singular at x_hat(0) "
                              f"(condition number {cond:.3g}); use epsilon > 0")
    r = cfg.reference
    if len(r.amplitude) != m:
        raise ConfigError("reference.amplitude", f"plant {plant.name} has {m} outputs, the reference gives {len(r.amplitude)}")
    reference = Reference(tuple(r.amplitude), tuple(r.omega), tuple(r.phase), tuple(r.offset), plant.relative_degrees)
    channels = tuple(int(ch) for ch in cfg.delay.channels) if cfg.delay.kind != DelayKind.none else ()
    if any(not 0 <= ch < m for ch in channels):
        raise ConfigError("delay.channels", f"must be 0-based output channels below {m}, got {list(channels)}")
    h = cfg.hysteresis
    backlash = Backlash(h.alpha, h.c, h.b1, h.w0) if h.enabled else None
    s = cfg.sim
    settings = Settings(dt=s.dt, n_steps=int(round(s.horizon / s.dt)), method=s.method,
                        divergence_bound=s.divergence_bound, record_every=s.record_every)
    # The observer error's fastest linear part, e' = (A − K_OCᵀ − BR⁻¹Cᵀ)e ((32) with (41)),
    # must lie in RK4's stability region at this dt, or the integration itself diverges.
    robust = B @ np.linalg.inv(R) @ C.T if fuzzy else 0.0 * A  # u_inf (41) is part of the fuzzy law only
    eig_fast = np.linalg.eigvals(A - K_O @ C.T - robust)
    growth = rk4_amplification(eig_fast, s.dt)
    if s.method == Method.rk4 and growth > 1:
        raise ConfigError("sim.dt", f"RK4 at dt={s.dt} amplifies the observer mode "
                          f"{eig_fast[np.argmax(np.abs(eig_fast))]:.4g} (|R(lambda dt)|={growth:.3g} > 1); "
                          "reduce sim.dt or raise controller.rho")
    report = {
        "rk4_amplification": growth,
        "eig_A_BKc": eig_c, "eig_A_KoC": eig_o, "lyapunov_P1_residual": P1.residual,
        "riccati_P2_residual": P2.residual, "P2_min_eig": float(np.linalg.eigvalsh(P2.P).min()),
        "spr_P2B_minus_C": spr_residual(P2.P, B, C),
    }
    return Design(plant, controller, Theta0, np.asarray(list(cfg.plant.x0), dtype=float), x_hat0,
                  reference, _delay(cfg), channels, backlash, settings, report)


def check(cfg) -> None:
    """Every check of `design`, of a one-seed scenario and of the engine's constants (an
    unsupported plant, approximator, delay, ... is refused here), without simulating."""
    from .compiled import UnsupportedError, build
    from .compiled.engine import check_compiles
    from .compiled.kernel import KERNEL_DIR_ENV, kernel_dir

    d = design(cfg)
    directory = kernel_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        writable = os.access(directory, os.W_OK | os.X_OK)
    except OSError:
        writable = False
    if not writable:
        raise ConfigError(KERNEL_DIR_ENV, f"{directory} (the cache of the compiled loop) cannot be written; "
                          f"set {KERNEL_DIR_ENV} to a writable directory")
    plant, controller, scenario, settings, x0, x_hat0, Theta0 = batch_inputs(cfg, d, [0])
    try:
        build(plant, controller, scenario, settings, 1, *Theta0.shape[1:])
        check_compiles(plant, controller, scenario, settings, x0, x_hat0, Theta0)
    except UnsupportedError as exc:
        raise ConfigError(exc.key, str(exc)) from None


def describe(cfg) -> dict:
    """Names, units and grid of the runs a config produces (for the traces file)."""
    plant = _plant(cfg)
    return {
        "output_names": list(plant.output_names), "output_units": list(plant.output_units),
        "input_names": list(plant.input_names), "input_units": list(plant.input_units),
        "state_names": list(plant.state_names), "state_units": list(plant.state_units),
        "dt": float(cfg.sim.dt), "horizon": float(cfg.sim.horizon),
    }


def _streams(seed: int) -> dict[str, np.random.Generator]:
    children = np.random.SeedSequence(seed).spawn(len(_STREAMS))
    return {name: np.random.default_rng(child) for name, child in zip(_STREAMS, children)}


def _sinusoid_bank(rng, m: int, count: int, amplitude: float, bandwidth: float, gaussian: bool):
    """Per-run (m, count) frequencies, phases and weights of a sum of sinusoids with RMS `amplitude`.

    sinusoids: equal weights, random phases, frequencies uniform in (0, bandwidth].
    bandlimited: Gaussian weights (the spectral representation of a band-limited
    Gaussian process with a flat spectrum on (0, bandwidth]).
    """
    omega = rng.uniform(0.0, bandwidth, size=(m, count))
    phase = rng.uniform(0.0, 2 * np.pi, size=(m, count))
    weight = rng.standard_normal((m, count)) if gaussian else np.ones((m, count))
    return omega, phase, amplitude * math.sqrt(2.0 / count) * weight


@dataclass(frozen=True)
class SinusoidSum:
    """d(t) of (1) for N runs: Σ_k weight·sin(ω t + φ) over the last axis of (N, m, K) arrays."""

    omega: np.ndarray
    phase: np.ndarray
    weight: np.ndarray

    def __call__(self, t: float) -> np.ndarray:
        return np.sum(self.weight * np.sin(self.omega * t + self.phase), axis=-1)


def _uncertain_plant(cfg, plant, seeds, streams):
    """The plant with each run's parameter draws (plant.uncertainty); ConfigError names the
    first seed whose draw the plant refuses (e.g. a mass drawn below 0)."""
    unc = dict(cfg.plant.uncertainty)
    if not unc:
        return plant
    params = plant.params
    unknown = sorted(set(unc) - set(params))
    if unknown:
        raise ConfigError("plant.uncertainty", f"plant {plant.name} has no parameter(s) {unknown}")
    draws = {k: np.array([float(params[k]) * (1.0 + s["plant"].uniform(-w, w)) for s in streams])
             for k, w in sorted(unc.items())}
    try:
        return plant.with_params(**draws)
    except ValueError:
        for i, seed in enumerate(seeds):  # find the first offending run for the message
            try:
                plant.with_params(**{k: float(v[i]) for k, v in draws.items()})
            except ValueError as exc:
                values = ", ".join(f"{k}={float(v[i]):.4g}" for k, v in draws.items())
                raise ConfigError("plant.uncertainty", f"seed {seed} draws {values}, which the plant refuses "
                                  f"({exc}); narrow the half-widths") from None
        raise


def check_draws(cfg, seeds, chunk: int = 4096) -> None:
    """Every seed's per-run draws validated before any run is simulated (only the plant
    stream is drawn, as `draw_scenario` draws it; chunked to bound memory)."""
    if not dict(cfg.plant.uncertainty):
        return
    plant = _plant(cfg)
    for i in range(0, len(seeds), chunk):
        part = seeds[i:i + chunk]
        _uncertain_plant(cfg, plant, part, [_streams(seed) for seed in part])


def draw_scenario(cfg, d: Design, seeds) -> tuple[Scenario, np.ndarray, np.ndarray, object]:
    """Per-run pieces drawn from each seed's own streams, stacked into a batch."""
    streams = [_streams(seed) for seed in seeds]
    N, n, m = len(seeds), d.plant.n, d.plant.m
    plant = d.plant
    plant = _uncertain_plant(cfg, plant, seeds, streams)
    x0 = np.stack([d.x0 + cfg.plant.x0_noise_std * s["x0"].standard_normal(n) for s in streams])
    dist = cfg.disturbance
    disturbance = None
    if dist.kind != DisturbanceKind.none and dist.amplitude > 0:
        count = dist.n_components if dist.kind == DisturbanceKind.sinusoids else 64
        banks = [_sinusoid_bank(s["disturbance"], m, count, dist.amplitude, dist.bandwidth,
                                gaussian=dist.kind == DisturbanceKind.bandlimited) for s in streams]
        disturbance = SinusoidSum(*(np.stack(parts) for parts in zip(*banks)))
    noise = None
    if dist.noise_std > 0:
        steps = d.settings.n_steps + 1
        noise = np.stack([dist.noise_std * s["noise"].standard_normal((steps, m)) for s in streams], axis=1)
    scenario = Scenario(d.reference, d.delay, d.delayed_channels, d.backlash, disturbance, noise)
    return scenario, x0, np.broadcast_to(d.x_hat0, (N, n)).copy(), plant


def run_batch(cfg, seeds, progress=None) -> list[dict]:
    """Simulate the runs of `seeds` in lockstep; one result dict per seed (see runner).
    progress: as it2exp.compiled.simulate takes it."""
    from .compiled import simulate

    seeds = [int(s) for s in seeds]
    return batch_results(seeds, simulate(*batch_inputs(cfg, design(cfg), seeds), progress=progress))


def batch_inputs(cfg, d: Design, seeds: list[int]) -> tuple:
    """The arguments of the engine for the runs of `seeds`: (plant, controller, scenario,
    settings, x0, x̂0, Θ0), as `it2exp.compiled.simulate` takes them."""
    scenario, x0, x_hat0, plant = draw_scenario(cfg, d, seeds)
    Theta0 = np.broadcast_to(d.Theta0, (len(seeds),) + d.Theta0.shape).copy()
    return plant, d.controller, scenario, d.settings, x0, x_hat0, Theta0


def batch_results(seeds: list[int], res: Result) -> list[dict]:
    """One result dict per seed (its traces, status and metrics) from the batch's Result."""
    metrics = tracking_metrics(res.t, res.y, res.y_ref, res.u,
                               integrals=None if res.iae is None else (res.iae, res.iau))  # (27.6)
    results = []
    for i, seed in enumerate(seeds):
        diverged = bool(res.diverged[i])
        results.append({
            "seed": seed,
            "status": "diverged" if diverged else "ok",
            "diverged_time": float(res.diverged_time[i]),
            "datasets": {
                "t": res.t, "y": res.y[i], "y_ref": res.y_ref, "u": res.u[i], "u_applied": res.u_applied[i],
                "x": res.x[i], "x_hat": res.x_hat[i], "theta0_hat": res.theta0_hat[i],
                "theta1_norm": res.theta1_norm[i], "theta2_norm": res.theta2_norm[i],
            },
            "metrics": {k: (np.full_like(v[i], np.nan) if diverged else v[i]) for k, v in metrics.items()},
        })
    return results
