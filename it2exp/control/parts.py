"""Config nodes into the controller's parts: checked matrices, the fuzzy approximator and its
initial consequents (what the fuzzy controller plug-ins build; it2exp.experiment builds
the rest of a design)."""
from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError
from ..fuzzy.approximator import IT2Approximator, Type1Approximator
from ..fuzzy.sets import RuleBase, sigma_from
from ..options import ApproximatorKind, Nominal


def get(node, key, default=None):
    try:
        value = node[key]
    except (KeyError, TypeError, AttributeError):
        value = getattr(node, key, default)
    return default if value is None else value


def matrix(key: str, value, shape, meaning: str = "n states x m outputs") -> np.ndarray:
    """`value` as a finite float matrix of `shape`, whose dimensions `meaning` names."""
    try:
        M = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, f"must be a numeric matrix of shape {shape}") from None
    if M.shape != shape:
        raise ConfigError(key, f"must have shape {shape} ({meaning}), got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ConfigError(key, "must be finite")
    return M


# Beyond sqrt(-2 ln(smallest normal float)) standard deviations a Gaussian underflows to 0.
_UNDERFLOW_SIGMAS = math.sqrt(-2.0 * math.log(np.finfo(float).tiny))


def approximator_from(cfg, n: int):
    a = cfg.approximator
    try:
        sigma = sigma_from(a.sigma, a.sigma_is)
    except ValueError as exc:
        raise ConfigError("approximator", str(exc)) from None
    limit = _UNDERFLOW_SIGMAS * float(np.min(sigma))
    if a.kind == ApproximatorKind.it2 and a.delta >= limit:
        raise ConfigError("approximator.delta", f"must be below {_UNDERFLOW_SIGMAS:.4g} standard deviations "
                          f"({limit:.4g}), where every lower membership is 0 in floating "
                          f"point; got {a.delta}")
    try:
        rules = RuleBase.from_layout(n, list(a.centres), a.layout, sigma, a.delta)
        if a.kind == ApproximatorKind.it2:
            return IT2Approximator(rules, reducer=a.reducer, half=a.half)
        return Type1Approximator(rules)
    except ValueError as exc:
        raise ConfigError("approximator", str(exc)) from None


def initial_consequents(cfg, plant, M: int) -> np.ndarray:
    """(K, M) consequents: θ_{f_i} then θ_{g_ij} row-major (Sec. 5.1 values for the arm)."""
    m = plant.m
    theta = cfg.plant.theta0
    if cfg.controller.nominal == Nominal.exact:  # the fuzzy systems approximate ΔF = ΔG = 0
        return np.zeros((m + m * m, M))
    f = np.ones((m, M)) if get(theta, "f") is None else matrix("plant.theta0.f", get(theta, "f"), (m, M), "m outputs x M rules")
    if get(theta, "g") is None:
        g = np.broadcast_to(np.eye(m)[:, :, None], (m, m, M))
    else:
        try:
            g = np.asarray(get(theta, "g"), dtype=float)
        except (TypeError, ValueError):
            raise ConfigError("plant.theta0.g", f"must be numeric of shape ({m}, {m}, {M})") from None
        if g.shape != (m, m, M) or not np.all(np.isfinite(g)):
            raise ConfigError("plant.theta0.g", f"must be finite with shape ({m}, {m}, {M}) (m, m, rules), got {g.shape}")
    return np.concatenate([f, g.reshape(m * m, M)], axis=0)


def fuzzy_state(cfg, plant) -> tuple:
    """The fuzzy law's approximator and initial consequents Θ(0) (K, p) from the config."""
    approximator = approximator_from(cfg, plant.n)
    consequents = initial_consequents(cfg, plant, approximator.rules.centres.shape[0])
    return approximator, approximator.initial_theta(consequents, lr_offset=cfg.plant.theta0.lr_offset)
