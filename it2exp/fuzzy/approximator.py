"""Fuzzy approximators y(x) = theta^T xi(x) for K outputs, eqs. (22)-(28).

`IT2Approximator` is the interval type-2 system of Section 3: theta = [theta_l; theta_r]
(2M parameters per output), regressor w [xi_l; xi_r] with w = 1/2 as in (24) or w = 1 as
(25)-(26) read without the 1/2.  `Type1Approximator` is the type-1 system, theta (M per
output) and regressor f / sum f.  Both satisfy values == (theta * regressor).sum(-1) to
rounding; the controller's adaptive laws use the regressor.

Shapes: x (..., n), theta (..., K, n_params); leading axes broadcast.  Returns values
(..., K) and regressor (..., K, n_params): the K outputs stacked as in (27)-(28).  Note that
(27)-(28) write one xi shared by all outputs (Gamma = diag[xi_1, ..., xi_1]); that holds for
the type-1 and Nie-Tan bases, but with an exact reducer xi_l, xi_r depend on the output's own
theta through its switch points, so each output gets its own regressor row.
"""
from __future__ import annotations

import numpy as np

from it2exp.fuzzy.sets import RuleBase, finite_array
from it2exp.fuzzy.typereduce import EXACT_METHODS, REDUCERS, basis_unchecked, rule_dot, type1_basis_unchecked
from it2exp.options import Reducer


def _checked_rules(rules):
    if not isinstance(rules, RuleBase):
        raise ValueError(f"rules must be a RuleBase, got {type(rules).__name__}")
    return rules


def _checked_parameters(name, theta, n_params):
    """theta as (..., K, n_params) finite floats."""
    theta = finite_array(name, theta)
    if theta.ndim < 2 or theta.shape[-1] != n_params:
        raise ValueError(f"{name} must have shape (..., K, {n_params}), got {theta.shape}")
    return theta


class _Approximator:
    """What both approximators share: the rule base, the input checks and `evaluate`."""

    rules: RuleBase

    @property
    def n_inputs(self):
        """n, the length of the input vector x."""
        return self.rules.n_inputs

    def checked_inputs(self, x, theta):
        """(x, theta) as float arrays, validated as `evaluate` validates them.

        Parameters
        ----------
        x : array_like, shape (..., n)
            States, finite.
        theta : array_like, shape (..., K, n_params)
            Parameters, finite; leading axes broadcast with those of x.

        Raises
        ------
        ValueError
            Naming the argument whose type, shape or values are wrong.
        """
        x = finite_array("x", x)
        if x.ndim == 0 or x.shape[-1] != self.n_inputs:
            raise ValueError(f"x must have shape (..., {self.n_inputs}), got {x.shape}")
        theta = _checked_parameters("theta", theta, self.n_params)
        try:
            np.broadcast_shapes(x.shape[:-1], theta.shape[:-2])
        except ValueError:
            raise ValueError(
                f"mismatched shapes: x {x.shape} and theta {theta.shape} must have broadcastable leading axes"
            ) from None
        return x, theta

    def evaluate(self, x, theta):
        """values (..., K) and regressor (..., K, n_params) at states x (..., n) for theta
        (..., K, n_params): `evaluate_unchecked` after `checked_inputs`."""
        return self.evaluate_unchecked(*self.checked_inputs(x, theta))


class IT2Approximator(_Approximator):
    """Interval type-2 fuzzy approximator, (22)-(24): y = w (theta_l^T xi_l + theta_r^T xi_r).

    rules: the RuleBase (antecedents, firing (17)-(19)).
    reducer: a name in REDUCERS.  Every exact method gives the same basis (computed by the
        exhaustive switch-point evaluation, see typereduce.basis); "nie_tan" uses the
        approximate mid-firing basis.
    half: w = 1/2 (True, eq. (24)) or w = 1 (False, (25)-(26) without the 1/2).
    """

    def __init__(self, rules, reducer=Reducer.km, half=True):
        self.rules = _checked_rules(rules)
        if reducer not in REDUCERS:
            raise ValueError(f"reducer must be one of {', '.join(REDUCERS)}, got {reducer!r}")
        if not isinstance(half, (bool, np.bool_)):
            raise ValueError(f"half must be True or False, got {half!r}")
        self.reducer = reducer
        self.half = bool(half)
        self._exact = reducer in EXACT_METHODS
        self._weight = 0.5 if self.half else 1.0

    @property
    def n_params(self):
        """2M: theta = [theta_l; theta_r] per output."""
        return 2 * self.rules.n_rules

    def initial_theta(self, theta_consequents, lr_offset=0.0):
        """Parameters (..., K, 2M) from consequent values v (..., K, M): theta_l = v - lr_offset,
        theta_r = v + lr_offset (default 0: both start equal -- our reading, the paper does not say)."""
        values = _checked_parameters("theta_consequents", theta_consequents, self.rules.n_rules)
        offset = finite_array("lr_offset", lr_offset)
        if (offset < 0).any():
            raise ValueError("lr_offset must be >= 0 (found lr_offset < 0)")
        try:
            return np.concatenate(np.broadcast_arrays(values - offset, values + offset), axis=-1)
        except ValueError:
            raise ValueError(f"lr_offset of shape {offset.shape} does not broadcast to {values.shape}") from None

    def evaluate(self, x, theta):
        """values (..., K) and regressor (..., K, 2M) at states x (..., n) for theta (..., K, 2M).

        The firing interval is computed once per state and shared by the K outputs; each
        output has its own switch points (its own theta).  values == (theta * regressor).sum(-1)
        to rounding; values are computed as (24) literally, so that with delta = 0 and
        theta_l = theta_r they equal Type1Approximator's bit for bit.
        """
        return super().evaluate(x, theta)

    def evaluate_unchecked(self, x, theta):
        """`evaluate` without input validation, for the simulator's hot loop: a diverging
        run's non-finite state must not stop the batch (the simulator marks it diverged)."""
        m = self.rules.n_rules
        f_lower, f_upper = self.rules.firing_interval_unchecked(x)  # (17)-(19), once per state
        theta_l, theta_r = theta[..., :m], theta[..., m:]
        # (20)-(23) per output (its own switch points), the firing broadcast over the K outputs
        _, _, xi_l, xi_r = basis_unchecked(f_lower[..., None, :], f_upper[..., None, :], theta_l, theta_r, exact=self._exact)
        # (22)-(24): y = w (theta_l^T xi_l + theta_r^T xi_r) = w theta^T [xi_l; xi_r]
        values = self._weight * (rule_dot(theta_l, xi_l) + rule_dot(theta_r, xi_r))
        return values, self._weight * np.concatenate([xi_l, xi_r], axis=-1)


class Type1Approximator(_Approximator):
    """Type-1 fuzzy approximator: y = theta^T xi with xi = f / sum f (xi = 1/M if all f are 0)."""

    def __init__(self, rules):
        self.rules = _checked_rules(rules)

    @property
    def n_params(self):
        """M: one consequent per rule and output."""
        return self.rules.n_rules

    def initial_theta(self, theta_consequents, lr_offset=0.0):
        """Parameters (..., K, M): the consequent values themselves (validated copy).

        lr_offset is accepted for a signature shared with IT2Approximator; a type-1 system has
        no left/right consequents, so only 0 is valid."""
        if (finite_array("lr_offset", lr_offset) != 0).any():
            raise ValueError("lr_offset must be 0 for a type-1 approximator (it has no theta_l, theta_r)")
        return _checked_parameters("theta_consequents", theta_consequents, self.n_params).copy()

    def evaluate(self, x, theta):
        """values (..., K) and regressor (..., K, M) at states x (..., n) for theta (..., K, M);
        the regressor is the same for every output."""
        return super().evaluate(x, theta)

    def evaluate_unchecked(self, x, theta):
        """`evaluate` without input validation (see IT2Approximator.evaluate_unchecked)."""
        xi = type1_basis_unchecked(self.rules.firing_type1_unchecked(x))
        shape = np.broadcast_shapes(xi.shape[:-1] + (1, self.n_params), theta.shape)
        regressor = np.broadcast_to(xi[..., None, :], shape).copy()
        return rule_dot(theta, regressor), regressor
