"""The plant class (1)/(10)/(11) of the paper, shared by every plant.

A plant has m outputs y_i with relative degrees r_i and n = Σ r_i states, ordered
block by block as in (1):

    x = [y_1, ẏ_1, …, y_1^(r_1−1), y_2, …, y_m^(r_m−1)].

Within block i the states form a chain of integrators; only the last state of the
block carries dynamics (10):

    y_i^(r_i) = f_i(x) + Σ_j G_ij(x) · actuator_j − d_i.

A subclass is a plug-in (docs/extending.md): it writes F(x) = [f_1, …, f_m] and
G(x) = [G_ij] once, as the static method ``drift_and_gain(x, k, F, G)`` in plain
Python that numba compiles (numpy functions on scalars, no allocation), and names its
parameters (``DEFAULTS``) and, optionally, the per-run constants that function reads
(``kernel_coefficients``). The compiled loop (it2exp.compiled) calls it per run at
every RK4 stage; the numpy methods here (`drift`, `input_gain`, `rhs`, ...) call the
same function on whole batches. A subclass never sees the integrator, the validation
or the per-run parameter broadcasting, which live here.

Parameters are Python floats or arrays of shape (N,) (one value per run). An array
parameter is broadcast against the leading axis of the state, so a state batch
(N, n) with parameters (N,) simulates N different plants in lockstep.
"""

from __future__ import annotations

import abc
import copy
import functools
import types
from typing import Callable, ClassVar, Optional

import numpy as np

from ..batched import matvec


def canonical_form(relative_degrees) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of (10)–(11): A = diag(A_i), B = diag(B_i), C = diag(C_i).

    A_i is the r_i × r_i upper shift matrix, B_i = e_{r_i} and C_i = e_1, so that
    ẋ = A x + B(·) and y = Cᵀx. Shapes: A (n, n), B (n, m), C (n, m).
    """
    degrees = _checked_relative_degrees(relative_degrees, owner="canonical_form")
    n, m = sum(degrees), len(degrees)
    a, b, c = np.zeros((n, n)), np.zeros((n, m)), np.zeros((n, m))
    start = 0
    for i, r in enumerate(degrees):
        for j in range(start, start + r - 1):
            a[j, j + 1] = 1.0  # A_i: ẋ_j = x_{j+1}
        b[start + r - 1, i] = 1.0  # B_i = [0 … 0 1]ᵀ
        c[start, i] = 1.0  # C_iᵀ = [1 0 … 0]
        start += r
    return a, b, c


def stack_matrix(rows) -> np.ndarray:
    """Stack nested lists of broadcastable arrays into an array of shape (..., k, l)."""
    out = np.empty(np.broadcast(*[e for row in rows for e in row]).shape + (len(rows), len(rows[0])))
    for i, row in enumerate(rows):
        for j, entry in enumerate(row):
            out[..., i, j] = entry
    return out


def stack_vector(entries) -> np.ndarray:
    """Stack a list of broadcastable arrays into an array of shape (..., k)."""
    return stack_matrix([entries])[..., 0, :]


def inverse_2x2(mat: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a batch of 2 × 2 matrices (..., 2, 2)."""
    a, b = mat[..., 0, 0], mat[..., 0, 1]
    c, d = mat[..., 1, 0], mat[..., 1, 1]
    det = a * d - b * c
    return stack_matrix([[d, -b], [-c, a]]) / det[..., None, None]



def _checked_relative_degrees(relative_degrees, owner: str) -> tuple[int, ...]:
    degrees = tuple(relative_degrees)
    if not degrees or not all(isinstance(r, (int, np.integer)) and r >= 1 for r in degrees):
        raise ValueError(f"{owner}: relative_degrees must be a non-empty sequence of integers ≥ 1, got {relative_degrees!r}")
    return tuple(int(r) for r in degrees)


class Plant(abc.ABC):
    """Abstract plant of the class (1)/(10): chain-of-integrator blocks with drift F and gain G.

    Class attributes a subclass sets: ``name``, ``relative_degrees``, ``state_names``,
    ``state_units``, ``output_names``, ``output_units``, ``input_names``,
    ``input_units``, ``DEFAULTS`` (parameter name → default value) and optionally
    ``POSITIVE`` (parameter names that must be > 0).
    """

    # Parameters of a linear-in-parameters regressor Y(q, q̇, q̇_r, q̈_r) a of the plant's
    # dynamics, for the slotine_li law (the static method ``regressor``); None: none.
    REGRESSOR_PARAMETERS: ClassVar[Optional[int]] = None
    regressor: ClassVar[Optional[Callable]] = None

    name: ClassVar[str]
    relative_degrees: ClassVar[tuple[int, ...]]
    state_names: ClassVar[tuple[str, ...]]
    state_units: ClassVar[tuple[str, ...]]
    output_names: ClassVar[tuple[str, ...]]
    output_units: ClassVar[tuple[str, ...]]
    input_names: ClassVar[tuple[str, ...]]
    input_units: ClassVar[tuple[str, ...]]
    DEFAULTS: ClassVar[dict[str, float]]
    POSITIVE: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, **params):
        self._params = self._checked_params({**self.DEFAULTS, **params})
        self.validate()

    # ----- structure -------------------------------------------------------------
    @property
    def n(self) -> int:
        """State dimension n = Σ r_i."""
        return sum(self.relative_degrees)

    @property
    def m(self) -> int:
        """Number of outputs (= number of inputs)."""
        return len(self.relative_degrees)

    @property
    def output_indices(self) -> tuple[int, ...]:
        """Position of y_i in x: the first state of each block."""
        return tuple(int(k) for k in np.cumsum((0,) + tuple(self.relative_degrees[:-1])))

    @property
    def params(self) -> dict:
        """Current parameter values (floats or read-only (N,) arrays)."""
        return dict(self._params)

    def with_params(self, **overrides) -> "Plant":
        """A new plant with some parameters replaced (floats or (N,) arrays)."""
        new = copy.copy(self)
        new._params = self._checked_params({**self._params, **overrides})
        new.validate()
        return new

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in self._params.items())})"

    # ----- validation ------------------------------------------------------------
    def _error(self, field: str, constraint: str) -> ValueError:
        return ValueError(f"plant {self.name!r}: {field} {constraint}")

    def _checked_params(self, params: dict) -> dict:
        checked, lengths = {}, set()
        for key, value in params.items():
            if key not in self.DEFAULTS:
                raise self._error(key, f"is not a parameter (known: {', '.join(self.DEFAULTS)})")
            if np.iscomplexobj(value) or not np.issubdtype(np.asarray(value).dtype, np.number):
                raise self._error(key, f"must be a real number or a (N,) array of them, got {value!r}")
            arr = np.array(value, dtype=float)
            if arr.ndim > 1 or arr.size == 0:
                raise self._error(key, f"must be a float or an array of shape (N,), got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise self._error(key, f"must be finite, got {value!r}")
            if key in self.POSITIVE and not np.all(arr > 0):
                raise self._error(key, f"must be > 0, got {value!r}")
            if arr.ndim == 1:
                lengths.add(arr.shape[0])
                arr.flags.writeable = False
                checked[key] = arr
            else:
                checked[key] = float(arr)
        if len(lengths) > 1:
            raise self._error("params", f"arrays must share one length N, got lengths {sorted(lengths)}")
        return checked

    def validate(self) -> None:
        """Check the declared structure and that F, G at a probe state are finite, G (m, m) and invertible."""
        _checked_relative_degrees(self.relative_degrees, owner=f"plant {self.name!r}")
        for field, expected in (
            ("state_names", self.n),
            ("state_units", self.n),
            ("output_names", self.m),
            ("output_units", self.m),
            ("input_names", self.m),
            ("input_units", self.m),
        ):
            got = len(getattr(self, field))
            if got != expected:
                raise self._error(field, f"must have {expected} entries (n = Σ r_i = {self.n}, m = {self.m}), got {got}")
        self.check_state(np.zeros((self._batch_length() or 1, self.n)), "the probe state x = 0")

    def check_state(self, x, where: str) -> None:
        """ValueError unless F, G of `drift_and_gain` at the states x (N, n) are finite, every
        entry is assigned and G is invertible (Assumption 1); `where` names the states."""
        probe, p = self._prepare(x, where)
        try:
            with np.errstate(all="ignore"):  # a non-finite F or G is reported below, by entry
                drift, gain = self._drift_and_gain(probe, p)
        except (IndexError, ValueError, TypeError, AttributeError, ArithmeticError) as exc:
            raise self._error("drift_and_gain", f"fails at {where} (n = {self.n}, m = {self.m}: x[0 … {self.n - 1}], "
                              f"F[0 … {self.m - 1}], G[0 … {self.m - 1}, 0 … {self.m - 1}]): "
                              f"{type(exc).__name__}: {exc}") from None
        for field, value in (("F", drift), ("G", gain)):
            if not np.all(np.isfinite(value)):
                bad = np.argwhere(~np.isfinite(value.reshape(-1, *value.shape[probe.ndim - 1:])))[0][1:]
                raise self._error("drift_and_gain", f"leaves {field}[{', '.join(map(str, bad))}] non-finite or unassigned "
                                  f"at {where}")
        if np.any(np.linalg.det(gain) == 0):
            raise self._error("drift_and_gain", f"gives a singular G at {where} (Assumption 1: G invertible)")

    def _batch_length(self) -> int | None:
        for value in self._params.values():
            if isinstance(value, np.ndarray):
                return value.shape[0]
        return None

    def _checked_array(self, value, field: str, last: int) -> np.ndarray:
        if np.iscomplexobj(value) or not np.issubdtype(np.asarray(value).dtype, np.number):
            raise self._error(field, f"must be a real array, got {type(value).__name__}")
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != last:
            raise self._error(field, f"must have shape (..., {last}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise self._error(field, "must be finite")
        return arr

    def _prepare(self, x, field: str = "x") -> tuple[np.ndarray, types.SimpleNamespace]:
        """Validated state (..., n) and the parameters shaped to broadcast against its batch axes."""
        arr = self._checked_array(x, field, self.n)
        length = self._batch_length()
        if length is not None and arr.ndim >= 2 and arr.shape[0] not in (1, length):
            raise self._error(field, f"leading axis must be 1 or N = {length} (per-run parameters), got {arr.shape}")
        return arr, self._shaped(arr)

    def _shaped(self, arr: np.ndarray) -> types.SimpleNamespace:
        """The parameters shaped to broadcast against the batch axes of a state (..., n)."""
        trailing = (1,) * max(arr.ndim - 2, 0)
        return types.SimpleNamespace(**{k: v.reshape(v.shape + trailing) if isinstance(v, np.ndarray) else v
                                        for k, v in self._params.items()})

    # ----- model: the plug-in's definition, and its numpy evaluation ----------------
    @staticmethod
    @abc.abstractmethod
    def drift_and_gain(x, k, F, G) -> None:
        """F(x) and G(x) of (10) into F (m,) and G (m, m), written once for both engines.

        x: the n states (x[0] … x[n−1]); k: the per-run constants of
        `kernel_coefficients` by name (k.a1, …). In the compiled loop x, F, G are one
        run's 1-D/2-D views and k one run's record; in the numpy methods they carry
        trailing batch axes (x (n, ...), F (m, ...), G (m, m, ...)) and k's fields
        broadcast against them. So: index the leading axes only, use numpy's functions
        (np.cos, not math.cos), assign every entry of F and G, allocate nothing.
        """

    def kernel_coefficients(self, p: types.SimpleNamespace) -> dict:
        """The named per-run constants `drift_and_gain` reads, from the parameters ``p``
        (floats or (N,) arrays): by default the parameters themselves. A plant computes
        here what depends on its parameters alone (e.g. the arm's a_1 … a_4), once per run."""
        return dict(vars(p))

    def _drift_and_gain(self, x: np.ndarray, p: types.SimpleNamespace) -> tuple[np.ndarray, np.ndarray]:
        """(F(x) (..., m), G(x) (..., m, m)) by `drift_and_gain` on the whole batch."""
        k = types.SimpleNamespace(**self.kernel_coefficients(p))
        batch = np.broadcast_shapes(x.shape[:-1], *(np.shape(v) for v in vars(k).values()))
        F, G = np.full((self.m,) + batch, np.nan), np.full((self.m, self.m) + batch, np.nan)
        self.drift_and_gain(np.moveaxis(x, -1, 0), k, F, G)
        return np.moveaxis(F, 0, -1), np.moveaxis(G, (0, 1), (-2, -1))

    def _drift(self, x: np.ndarray, p: types.SimpleNamespace) -> np.ndarray:
        return self._drift_and_gain(x, p)[0]

    def _input_gain(self, x: np.ndarray, p: types.SimpleNamespace) -> np.ndarray:
        return self._drift_and_gain(x, p)[1]

    def drift(self, x) -> np.ndarray:
        """F(x), shape (..., m): the f_i of (1)."""
        return self._drift(*self._prepare(x))

    def input_gain(self, x) -> np.ndarray:
        """G(x), shape (..., m, m): the g_ij of (1)."""
        return self._input_gain(*self._prepare(x))

    def drift_unchecked(self, x: np.ndarray) -> np.ndarray:
        """`drift` for the controller's hot loop (F₀₁ = F, Remark 2): x (N, n) is the
        simulator's own array, not re-checked, so a non-finite stage state of a diverging
        run propagates (the simulator then marks the run diverged) instead of raising."""
        return self._drift(x, self._shaped(x))

    def input_gain_unchecked(self, x: np.ndarray) -> np.ndarray:
        """`input_gain` for the controller's hot loop (G₀ = G), as `drift_unchecked`."""
        return self._input_gain(x, self._shaped(x))

    def output(self, x) -> np.ndarray:
        """y = Cᵀx (10), shape (..., m)."""
        return self._checked_array(x, "x", self.n)[..., list(self.output_indices)]

    def rhs(self, x, actuator, x_delayed=None, delayed_channels=(), disturbance=None) -> np.ndarray:
        """ẋ of (10): chain of integrators, last state of block i gets f_i + Σ_j G_ij·actuator_j − d_i.

        ``actuator`` (..., m) is what reaches the plant (ω = P[u] after a hysteresis).
        For the output channels in ``delayed_channels`` (0-based), f_i is evaluated at
        ``x_delayed`` = x(t − τ(t)) instead of x (this is how (67) delays f_2 only);
        G stays at x(t). ``disturbance`` d (..., m) enters with a minus sign as in (1).
        """
        x, p = self._prepare(x)
        u = self._checked_array(actuator, "actuator", self.m)
        channels = self._checked_channels(delayed_channels)
        d = None if disturbance is None else self._checked_array(disturbance, "disturbance", self.m)
        xd = None if x_delayed is None else self._prepare(x_delayed, "x_delayed")[0]
        if channels and xd is None:
            raise self._error("x_delayed", f"is required when delayed_channels = {channels}")
        if xd is not None and xd.shape != x.shape:
            raise self._error("x_delayed", f"must have the shape of x {x.shape}, got {xd.shape}")
        try:
            batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1], () if d is None else d.shape[:-1])
        except ValueError:
            raise self._error("actuator/disturbance", f"batch axes must broadcast with x {x.shape}") from None

        return self._vector_field(x, p, u, channels, xd, d, batch)

    def _vector_field(self, x, p, u, channels, xd, d, batch) -> np.ndarray:
        """ẋ of (10) from trusted inputs (shared by `rhs` and `fast_rhs`)."""
        f, gain = self._drift_and_gain(x, p)
        if channels:
            f = f.copy()
            f[..., list(channels)] = self._drift(xd, p)[..., list(channels)]  # (67): f_i(x(t − τ))
        accel = f + matvec(gain, u)  # (10): f_i + Σ_j g_ij u_j
        if d is not None:
            accel = accel - d  # (1): − d_i
        return self._assemble(x, accel, batch)

    def fast_rhs(self, delayed_channels=()):
        """`rhs` for the simulator's hot loop: (x (N, n), actuator (N, m), x_delayed, d) -> ẋ.

        The channels and parameters are checked once here; the arrays the simulator
        passes are its own (made from validated inputs), so they are not re-checked at
        every stage. Non-finite values propagate, and the simulator marks such runs diverged.
        """
        channels = self._checked_channels(delayed_channels)
        _, p = self._prepare(np.zeros((self._batch_length() or 1, self.n)))

        def vector_field(x, actuator, x_delayed=None, disturbance=None):
            return self._vector_field(x, p, actuator, channels, x_delayed, disturbance, x.shape[:-1])

        return vector_field

    def _checked_channels(self, delayed_channels) -> tuple[int, ...]:
        channels = tuple(delayed_channels)
        if not all(isinstance(c, (int, np.integer)) and 0 <= c < self.m for c in channels) or len(set(channels)) != len(channels):
            raise self._error("delayed_channels", f"must be distinct 0-based output indices in [0, {self.m}), got {delayed_channels!r}")
        return tuple(int(c) for c in channels)

    @functools.cached_property
    def _block_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """(chain, ends): states with ẋ_j = x_{j+1}, and the last state of each block."""
        ends = np.cumsum(self.relative_degrees) - 1
        return np.flatnonzero(~np.isin(np.arange(self.n), ends)), ends

    def _assemble(self, x: np.ndarray, accel: np.ndarray, batch: tuple) -> np.ndarray:
        """ẋ from (10): ẋ_j = x_{j+1} inside a block, the block's last state gets ``accel``."""
        chain, ends = self._block_indices
        out = np.empty(np.broadcast_shapes(batch, accel.shape[:-1]) + (self.n,))
        out[..., chain] = x[..., chain + 1]
        out[..., ends] = accel
        return out
