"""The option sets: every string option of the config, declared once.

Each set is an `Option` enum whose member names are the strings a config writes
(``approximator.kind: type1``), and whose values are those names too. The schema (it2exp.config) types its fields with them, so
OmegaConf refuses any other string at composition, naming the key and the allowed
values; the core modules key their tables on the same members (``REDUCERS``,
``DRIFT_SIGNS``), and the engine maps them onto the loop's kinds
(it2exp.compiled.engine). Plants and controllers are not option sets but plug-ins
(it2exp.plants.PLANTS, it2exp.control.plugins.CONTROLLERS, or a ``_target_`` of yours). A member compares and hashes equal to its string
(``Reducer.km == "km"``), so code and tests that pass plain strings keep working.

Adding an option is one line here (``nie_tan = auto()`` in `Reducer`) plus its
implementation; a place that has no implementation for it yet refuses it by name.
This module imports nothing of the package: the schema and the core both depend on it.
"""
from __future__ import annotations

from enum import Enum, auto


class Option(str, Enum):
    """An option set: members whose name, value and str() are the string a config writes.

    Name and value must agree because OmegaConf writes and reads an enum field by the
    member's name while everything else (json, h5py, string comparison, dict lookup by a
    plain string) sees the str value. (enum.StrEnum would do, but needs Python 3.11.)
    """

    @staticmethod
    def _generate_next_value_(name, start, count, last_values):  # auto() gives the name itself
        return name

    __str__ = str.__str__
    __format__ = str.__format__


class DelayKind(Option):
    """delay.kind: τ(t) of (1)–(3)."""

    none = auto()  # τ = 0 (Case 1)
    constant = auto()  # τ = delay.tau
    sinusoidal = auto()  # τ = delay.amplitude · sin(delay.omega · t), (67)


class NegativeDelay(Option):
    """delay.negative: what a sinusoidal τ(t) < 0 means (errata 6)."""

    abs = auto()  # |τ|
    clip = auto()  # max(τ, 0)


class ApproximatorKind(Option):
    """approximator.kind: the fuzzy systems of Sec. 3."""

    it2 = auto()  # interval type-2, (16)–(28)
    type1 = auto()  # type-1, the same sets with certain means
    none = auto()  # no fuzzy system: what the comparators take


class Layout(Option):
    """approximator.layout: how 1-D centres become rules."""

    diagonal = auto()  # rule k has centre k on every input
    grid = auto()  # every combination of the centres over the inputs


class SigmaConvention(Option):
    """approximator.sigma_is: what the paper's "sigma = 2" is (errata 8b)."""

    std = auto()
    variance = auto()


class Reducer(Option):
    """approximator.reducer: the type reducer of (20)–(21)."""

    km = auto()
    ekm = auto()
    eiasc = auto()
    exhaustive = auto()
    nie_tan = auto()


class Feedback(Option):
    """What a comparator feeds back (controller.feedback)."""

    observer = auto()  # x̂ of the observer (29): output feedback
    state = auto()  # the plant's x: an idealised full-state comparator


class Regularization(Option):
    """controller.regularization: how (Ĝ + G₀) is inverted (Remark 3)."""

    tikhonov = auto()  # (GᵀG + εI)⁻¹Gᵀ
    none = auto()  # G⁻¹


class Nominal(Option):
    """controller.nominal: the nominal model F₀₁, G₀ of Remark 2."""

    zero = auto()
    exact = auto()  # F₀₁ = F, G₀ = G (the fuzzy systems approximate ΔF = ΔG = 0)


class DisturbanceKind(Option):
    """disturbance.kind: d(t) of (1), drawn per seed."""

    none = auto()
    sinusoids = auto()  # disturbance.n_components sinusoids with random phases
    bandlimited = auto()  # band-limited Gaussian noise


class Method(Option):
    """sim.method: how the control law meets the RK4 step."""

    rk4 = auto()  # evaluated at every stage (a continuous-time controller)
    zoh = auto()  # held over the step


class KcReading(Option):
    """errata.kc: the K_C of Sec. 5.1 (errata 1)."""

    corrected = auto()
    printed = auto()


class AdaptSign(Option):
    """errata.adapt_sign: the sign of the adaptive laws (44)–(45) (errata 2)."""

    derived = auto()
    printed = auto()


class DriftSign(Option):
    """errata.drift_sign: the arm's drift as (64) implies or as (65) prints it (errata 3)."""

    eq64 = auto()
    eq65 = auto()


class MetricReading(Option):
    """errata.metric: what Table 1's IAE and IAU are (errata 8)."""

    integral = auto()
    mean = auto()
