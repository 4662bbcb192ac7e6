"""Controllers as plug-ins: what a law reads, its adaptive state, its gains and its checks.

A controller is a subclass of `ControllerPlugin` (built-in or in a module of the
user's, named by ``controller._target_``). It states

- ``law``: its law, one function with the signature of
  it2exp.compiled.loop.controller_law, in plain Python that numba compiles
  (it2exp.control.laws holds the built-in ones);
- what the law reads: ``fuzzy`` (the fuzzy approximators of ``approximator``),
  ``reads_K_C`` (K_C of (13): its error dynamics are A − B K_Cᵀ, checked Hurwitz),
  ``nominal`` (the nominal model F₀, G₀: the plant's definition at the config's
  parameters), ``output_feedback`` (only the observer's x̂, never x);
- ``Params``: an optional dataclass of its own settings, read from
  ``controller.params`` and handed to the law as the record ``c.params[0]``;
- ``initial_state(cfg, plant)``: its approximator (or None) and the initial value of
  its adaptive state Θ(0) (K, p), whose rates the law writes (rows 2n + 1 … of X);
- ``gains(cfg, plant, parameters)``: the flat gain vector ``c.gains`` the law reads;
- ``check(cfg, plant)``: what else it needs of the plant or the config (ConfigError).

The built-in controllers below are the first users of this interface; see
docs/extending.md for one of the user's.
"""
from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Optional

import numpy as np

from ..config import ConfigError
from ..options import DriftSign
from . import laws
from .parts import fuzzy_state, get as _get, matrix


class ControllerPlugin:
    """The interface of a controller (see the module docstring); the defaults suit a law
    without a model, without K_C and without an adaptive state."""

    law: ClassVar = None
    label: ClassVar[Optional[str]] = None  # its name in a report's table (None: controller.kind)
    fuzzy: ClassVar[bool] = False
    reads_K_C: ClassVar[bool] = False
    nominal: ClassVar[bool] = False
    output_feedback: ClassVar[bool] = False
    compensators: ClassVar[bool] = False  # the fuzzy law's u_a, u_s and θ̂₀ (40)–(43), (31)
    gains_key: ClassVar[Optional[str]] = None  # the schema group of its gains (controller.<gains_key>)
    Params: ClassVar[Optional[type]] = None

    def initial_state(self, cfg, plant) -> tuple:
        return None, np.zeros((0, 0))

    def check(self, cfg, plant) -> None:
        pass

    def gains(self, cfg, plant, parameters: int) -> np.ndarray:
        """The gains of controller.<gains_key> in the order the law reads them: each list
        holds one value > 0 per joint (per adapted parameter for Gamma), or one value for
        all of them; > 0 is what makes the law's error dynamics Hurwitz (s = q̃̇ + Λq̃ with
        K_D > 0) or its adaptation a gradient flow (Γ > 0)."""
        node = _get(cfg.controller, self.gains_key) if self.gains_key else None
        if node is None:
            return np.zeros(0)
        gains = []
        for key in node.keys():
            if key == "a_hat0":  # initial estimates, not a gain
                continue
            size = parameters if key == "Gamma" else plant.m
            values = np.asarray(list(node[key]), dtype=float)
            if values.shape not in ((1,), (size,)) or not np.all(np.isfinite(values) & (values > 0)):
                raise ConfigError(f"controller.{self.gains_key}.{key}", f"must hold 1 or {size} finite values > 0 "
                                  f"({'one per parameter' if key == 'Gamma' else 'one per joint'}; the law is "
                                  f"stable only for positive gains), got {values.tolist()}")
            gains.append(np.broadcast_to(values, (size,)))
        return np.concatenate(gains)

    def params(self, cfg):
        """controller.params as the plug-in's `Params` dataclass (ConfigError naming the key)."""
        given = dict(_get(cfg.controller, "params", {}) or {})
        if self.Params is None:
            if given:
                raise ConfigError("controller.params", f"controller {cfg.controller.kind} takes no params, got {sorted(given)}")
            return None
        names = [f.name for f in dataclasses.fields(self.Params)]
        unknown = sorted(set(given) - set(names))
        if unknown:
            raise ConfigError(f"controller.params.{unknown[0]}", f"is not a parameter of controller "
                              f"{cfg.controller.kind} (known: {', '.join(names)})")
        try:
            return self.Params(**given)
        except (TypeError, ValueError) as exc:
            raise ConfigError("controller.params", str(exc)) from None


class FuzzyController(ControllerPlugin):
    """The fuzzy law's common part: the approximators and their initial consequents."""

    law = staticmethod(laws.fuzzy_law)
    fuzzy = True
    reads_K_C = True
    output_feedback = True

    def initial_state(self, cfg, plant) -> tuple:
        return fuzzy_state(cfg, plant)

    def check(self, cfg, plant) -> None:
        c = cfg.controller
        if c.g_min is not None:
            if not (math.isfinite(c.g_min) and c.g_min > 0):
                raise ConfigError("controller.g_min", f"must be finite and > 0 (the floor on the eigenvalues of "
                                  f"(G_hat + G_hat^T)/2), or null for no projection; got {c.g_min}")
            if plant.m > 2:
                raise ConfigError("controller.g_min", f"is implemented for m <= 2 outputs, plant {plant.name} has {plant.m}")


class IAIT2F(FuzzyController):
    """The paper's controller, (40) with u_inf, u_a, u_s and the adaptive θ̂₀ (31)."""

    label = "IAIT2F (40)–(47)"

    compensators = True


class Baseline(FuzzyController):
    """Our reading of the method of [24] (errata 9): the same observer and indirect adaptive
    law without u_a, u_s and θ̂₀ (held at 0)."""

    label = "[24], first reading (errata 9)"


class PD(ControllerPlugin):
    """Decentralised PD without a model, u = K_Cᵀ(x_d − x̂)."""

    label = "PD (K_C gains)"

    law = staticmethod(laws.pd_law)
    reads_K_C = True


class ComputedTorque(ControllerPlugin):
    """Exact feedback linearisation with the nominal plant, u = G(x̂)⁻¹(y_m^(r) + K_Cᵀê − F(x̂))."""

    label = "computed torque (nominal model)"

    law = staticmethod(laws.computed_torque_law)
    reads_K_C = True
    nominal = True


class SlotineLi(ControllerPlugin):
    """Slotine & Li's adaptive manipulator controller with the plant's regressor Y.

    References
    ----------
    J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991, Sect. 9.2.
    """

    label = "Slotine–Li adaptive"

    law = staticmethod(laws.slotine_li_law)
    gains_key = "slotine_li"

    def check(self, cfg, plant) -> None:
        if plant.REGRESSOR_PARAMETERS is None or type(plant).regressor is None or plant.m != 2 \
                or cfg.errata.drift_sign != DriftSign.eq64:
            raise ConfigError("controller.kind", f"slotine_li needs a plant with a regressor of two joints "
                              f"(REGRESSOR_PARAMETERS and regressor, as the arms of (64)) and "
                              f"errata.drift_sign=eq64; got plant {plant.name}, drift_sign {cfg.errata.drift_sign}")

    def initial_state(self, cfg, plant) -> tuple:
        P = plant.REGRESSOR_PARAMETERS
        a_hat0 = _get(cfg.controller.slotine_li, "a_hat0")
        a_hat0 = np.zeros(P) if a_hat0 is None else matrix("controller.slotine_li.a_hat0", [list(a_hat0)], (1, P),
                                                       f"one list of the {P} regressor parameters")[0]
        return None, a_hat0[None, :]


class SlidingMode(ControllerPlugin):
    """Sliding mode with a boundary layer and no model, on channels of relative degree 2."""

    label = "sliding mode (boundary layer)"

    law = staticmethod(laws.sliding_mode_law)
    gains_key = "sliding_mode"

    def check(self, cfg, plant) -> None:
        if tuple(plant.relative_degrees) != (2,) * plant.m:
            raise ConfigError("controller.kind", f"sliding_mode on relative degrees {tuple(plant.relative_degrees)} "
                              "(it needs 2 on every channel)")


# controller.kind -> its plug-in, for the built-in kinds (a user's controller is named by
# controller._target_ instead).
CONTROLLERS = {"iait2f": IAIT2F, "baseline": Baseline, "pd": PD, "computed_torque": ComputedTorque,
               "slotine_li": SlotineLi, "sliding_mode": SlidingMode}
