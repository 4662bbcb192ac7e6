"""Type-1 and interval type-2 Gaussian fuzzy sets and the rule base's firing, eqs. (16)-(19).

Symbols follow the paper: a rule base of M rules (16) on n inputs; rule i has, on input k,
an IT2 Gaussian antecedent with uncertain mean m in [c_ik - delta, c_ik + delta] and fixed
standard deviation sigma (Fig. 2).  Firing uses the product t-norm, (17)-(19).

All functions are pure numpy, batch-first and broadcast over leading axes.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..options import Firing, Layout, SigmaConvention


def finite_array(name, value):
    """`value` as a float array; ValueError naming `name` if it is not numeric or not finite."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    return array


def _positive_array(name, value):
    array = finite_array(name, value)
    if (array <= 0).any():
        raise ValueError(f"{name} must be > 0 (found {name} <= 0)")
    return array


def _nonnegative_array(name, value):
    array = finite_array(name, value)
    if (array < 0).any():
        raise ValueError(f"{name} must be >= 0 (found {name} < 0)")
    return array


def _require_broadcasts_to(name, array, shape):
    try:
        ok = np.broadcast_shapes(array.shape, shape) == shape
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"{name} of shape {array.shape} must broadcast to (M, n) = {shape}")


def _log_gaussian(distance, sigma):
    """log of exp(-(distance/sigma)^2 / 2)."""
    return -0.5 * np.square(distance / sigma)


def _log_upper(distance, delta, sigma):
    """log of the upper MF at |x - m| = distance: 1 inside [m-delta, m+delta], else the nearer Gaussian (Fig. 2)."""
    return _log_gaussian(np.maximum(distance - delta, 0.0), sigma)


def _log_lower(distance, delta, sigma):
    """log of the lower MF: the smaller of the two Gaussians, i.e. the one whose mean is farther (Fig. 2)."""
    return _log_gaussian(distance + delta, sigma)


def _sum_over_inputs(a):
    """sum over the last (input) axis; einsum avoids .sum(-1)'s per-row overhead for small n."""
    return np.einsum("...k->...", a)


def _exponentiated(normalisation, *log_firings):
    """exp of log-firings (..., M), the first the upper one; with log_sum_exp (errata 11) each
    less the state's largest upper log-firing, so that the largest upper firing is 1 and no
    fired rule underflows: the basis f / sum f is unchanged in exact arithmetic (it is
    invariant under a common scale of the firing) and keeps its precision far from every
    centre. Where no rule fires even in the log domain (every log-firing -inf: an infinite
    state) nothing is subtracted, so the firing is all zero and the unfired convention
    (typereduce: xi = 1/M) applies as with linear firing; a NaN state stays NaN."""
    if normalisation == Firing.log_sum_exp:
        shift = np.max(log_firings[0], axis=-1, keepdims=True)
        shift = np.where(shift > -np.inf, shift, 0.0)
        log_firings = tuple(log - shift for log in log_firings)
    return tuple(np.exp(log) for log in log_firings)


def gaussian(x, mean, sigma):
    """Type-1 Gaussian MF exp(-((x - mean)/sigma)^2 / 2); sigma is the standard deviation (> 0)."""
    x = finite_array("x", x)
    mean = finite_array("mean", mean)
    sigma = _positive_array("sigma", sigma)
    return np.exp(_log_gaussian(x - mean, sigma))


def it2_gaussian_uncertain_mean(x, mean, delta, sigma):
    """IT2 Gaussian with uncertain mean in [mean - delta, mean + delta] and std sigma (Fig. 2).

    Returns (lower, upper): the upper MF is 1 on [mean - delta, mean + delta] and the nearer
    Gaussian outside it; the lower MF is the smaller of the two Gaussians (they swap at x = mean).
    delta = 0 gives lower == upper == gaussian(x, mean, sigma).
    """
    x = finite_array("x", x)
    mean = finite_array("mean", mean)
    delta = _nonnegative_array("delta", delta)
    sigma = _positive_array("sigma", sigma)
    distance = np.abs(x - mean)
    return np.exp(_log_lower(distance, delta, sigma)), np.exp(_log_upper(distance, delta, sigma))


def sigma_from(value, convention=SigmaConvention.std):
    """The Gaussian standard deviation sigma from the paper's "sigma = value".

    convention "std": sigma = value (default); "variance": sigma = sqrt(value).
    """
    if convention not in tuple(SigmaConvention):
        raise ValueError(f"convention must be one of {', '.join(SigmaConvention)}, got {convention!r}")
    value = _positive_array("value", value)
    return value if convention == SigmaConvention.std else np.sqrt(value)


def _frozen(array):
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class RuleBase:
    """M rules (16) on n inputs with IT2 Gaussian uncertain-mean antecedents.

    centres: (M, n) antecedent centres c_ik (the mean of rule i on input k).
    sigma:   standard deviation, scalar or broadcastable to (M, n), > 0.
    delta:   half-width of the uncertain mean, scalar or broadcastable to (M, n), >= 0.
    normalisation: Firing.linear (the firing as (17)-(19) print it) or Firing.log_sum_exp
             (the firing of each state scaled so that its largest upper firing is 1; errata 11).
             The approximators' basis f / sum f is the same in exact arithmetic.
    """

    centres: np.ndarray
    sigma: np.ndarray
    delta: np.ndarray
    normalisation: Firing = Firing.linear

    def __post_init__(self):
        centres = finite_array("centres", self.centres)
        if centres.ndim != 2 or 0 in centres.shape:
            raise ValueError(f"centres must have shape (M, n) with M, n >= 1, got {centres.shape}")
        sigma = _positive_array("sigma", self.sigma)
        delta = _nonnegative_array("delta", self.delta)
        for name, array in (("sigma", sigma), ("delta", delta)):
            _require_broadcasts_to(name, array, centres.shape)
        if self.normalisation not in tuple(Firing):
            raise ValueError(f"normalisation must be one of {', '.join(Firing)}, got {self.normalisation!r}")
        object.__setattr__(self, "centres", _frozen(centres))
        object.__setattr__(self, "sigma", _frozen(sigma))
        object.__setattr__(self, "delta", _frozen(delta))

    @classmethod
    def from_layout(cls, n_inputs, centres_1d, layout, sigma, delta, normalisation=Firing.linear):
        """Rule base from 1-D centres.

        layout "diagonal": rule k uses centres_1d[k] on every input (M = len(centres_1d)),
        our reading of the paper's 7 rules on 4 inputs; "grid": every combination of
        centres_1d over the inputs (M = len(centres_1d) ** n_inputs). normalisation: as in RuleBase.
        """
        if isinstance(n_inputs, bool) or not isinstance(n_inputs, (int, np.integer)) or n_inputs < 1:
            raise ValueError(f"n_inputs must be an integer >= 1, got {n_inputs!r}")
        if layout not in tuple(Layout):
            raise ValueError(f"layout must be one of {', '.join(Layout)}, got {layout!r}")
        centres_1d = finite_array("centres_1d", centres_1d)
        if centres_1d.ndim != 1 or centres_1d.size == 0:
            raise ValueError(f"centres_1d must be a non-empty 1-D array, got shape {centres_1d.shape}")
        if layout == Layout.diagonal:
            centres = np.repeat(centres_1d[:, None], n_inputs, axis=1)
        else:
            centres = np.array(list(itertools.product(centres_1d, repeat=n_inputs)))
        return cls(centres=centres, sigma=sigma, delta=delta, normalisation=normalisation)

    @property
    def n_rules(self):
        """M, the number of rules."""
        return self.centres.shape[0]

    @property
    def n_inputs(self):
        """n, the number of inputs."""
        return self.centres.shape[1]

    def _checked_x(self, x):
        x = finite_array("x", x)
        if x.ndim == 0 or x.shape[-1] != self.n_inputs:
            raise ValueError(f"x must have shape (..., n) with n = {self.n_inputs}, got {x.shape}")
        return x

    def _distances(self, x):
        """|x_k - c_ik| of shape (..., M, n)."""
        return np.abs(x[..., None, :] - self.centres)

    def firing_interval_unchecked(self, x):
        """`firing_interval` without validating x (float (..., n)), for the approximators' hot
        path: (f_lower, f_upper) of (18)-(19), each (..., M)."""
        distance = self._distances(x)
        # (18)-(19): product over inputs of the lower / upper MFs, as exp of a sum of logs
        log_lower = _sum_over_inputs(_log_lower(distance, self.delta, self.sigma))
        log_upper = _sum_over_inputs(_log_upper(distance, self.delta, self.sigma))
        f_upper, f_lower = _exponentiated(self.normalisation, log_upper, log_lower)
        return f_lower, f_upper

    def firing_type1_unchecked(self, x):
        """`firing_type1` without validating x (float (..., n)): the product of the Gaussians
        at the centres, (..., M)."""
        return _exponentiated(self.normalisation, _sum_over_inputs(_log_gaussian(self._distances(x), self.sigma)))[0]

    def firing_interval(self, x):
        """Firing interval [f_lower, f_upper] of every rule, (17)-(19), product t-norm.

        x: (..., n) singleton inputs.  Returns (f_lower, f_upper), each (..., M); with
        normalisation=log_sum_exp, both scaled by the state's 1 / max f_upper.
        """
        return self.firing_interval_unchecked(self._checked_x(x))

    def firing_type1(self, x):
        """Type-1 firing f = prod_k exp(-((x_k - c_ik)/sigma)^2 / 2), (..., M); equals both
        ends of firing_interval when delta = 0 (with normalisation=log_sum_exp, scaled by 1 / max f)."""
        return self.firing_type1_unchecked(self._checked_x(x))
