"""`simulate_compiled`: it2exp.sim.simulate on numba kernels, same arguments, same Result.

The Python side checks that every part of the loop has a kernel (else NotImplementedError
naming the part, so a caller can fall back to the numpy reference explicitly), packs the
plant's, controller's and scenario's constants into a `kernels.Model`, tabulates d(t) at the
RK4 stage times by calling the scenario's own disturbance, runs the kernels and returns
the traces as an it2exp.sim.Result.
"""
from __future__ import annotations

import ctypes
import functools

import numpy as np

from ..delay import ConstantDelay, HistoryBuffer, NoDelay, SinusoidalDelay
from ..fuzzy.approximator import IT2Approximator, Type1Approximator, _checked_evaluation
from ..fuzzy.typereduce import EXACT_METHODS, _ends, _prepared
from ..plants import Plant
from ..sim import Result
from .kernels import (CONSTANT_DELAY, EXP, EXPM1, IT2_EXACT, IT2_NIE_TAN, LANES, NO_DELAY, SINUSOIDAL_ABS,
                      SINUSOIDAL_CLIP, TYPE1, Model, Outputs, eiasc_batch, evaluate_batch, numpy_cube, numpy_unary,
                      reference_table, run_block)
from .plants import pack_parameters, plant_kernel


class _UfuncHead(ctypes.Structure):
    """The leading fields of numpy's PyUFuncObject (public C API, numpy/ufuncobject.h)."""

    _fields_ = [("ob_refcnt", ctypes.c_ssize_t), ("ob_type", ctypes.c_void_p), ("nin", ctypes.c_int),
                ("nout", ctypes.c_int), ("nargs", ctypes.c_int), ("identity", ctypes.c_int),
                ("functions", ctypes.POINTER(ctypes.c_void_p)), ("data", ctypes.POINTER(ctypes.c_void_p)),
                ("ntypes", ctypes.c_int), ("reserved1", ctypes.c_int), ("name", ctypes.c_char_p),
                ("types", ctypes.POINTER(ctypes.c_char))]


def _float64_loop(ufunc) -> tuple[int, int]:
    """(function, data) addresses of the inner loop `ufunc` runs on float64 operands."""
    head = _UfuncHead.from_address(id(ufunc))
    float64 = [np.dtype(np.float64).num] * head.nargs
    for i in range(head.ntypes):
        if [ord(head.types[i * head.nargs + j]) for j in range(head.nargs)] == float64:
            return head.functions[i], head.data[i] or 0
    raise RuntimeError(f"compiled engine: numpy's {ufunc.__name__} has no float64 loop")


@functools.cache
def numpy_loops() -> np.ndarray:
    """Model.loops: numpy's own exp, expm1 and power loops (rows EXP, EXPM1, POWER), checked bit
    for bit against the ufuncs on random arguments (this process's addresses, so not cached on disk)."""
    loops = np.array([_float64_loop(u) for u in (np.exp, np.expm1, np.power)], dtype=np.int64)
    x = np.random.default_rng(0).uniform(-20.0, 5.0, 257)
    scratch, values = np.zeros(8, dtype=np.int64), np.zeros(3)
    for which, ufunc in ((EXP, np.exp), (EXPM1, np.expm1)):
        y = x.copy()
        numpy_unary(loops, which, y, 0, y.size, scratch)
        if not np.array_equal(y, ufunc(x)):
            raise RuntimeError(f"compiled engine: numpy's {ufunc.__name__} loop does not reproduce np.{ufunc.__name__}")
    if [numpy_cube(loops, v, values, scratch) for v in x] != list(x**3):
        raise RuntimeError("compiled engine: numpy's power loop does not reproduce np.power")
    return loops


# The kernels' lane width is the length of a tuple (a compile-time constant to numba, so each
# width is compiled once, on first use): width 1 is straight scalar code, width LANES loops
# over the runs in vector instructions. A block of LANES lanes costs about as much as
# WIDE_MIN runs one at a time (measured on case 3: ~10 ms a run in a full block, ~40 ms
# alone), so fewer rows than that go one at a time. Neither choice changes a bit.
NARROW, WIDE = (False,), (False,) * LANES
WIDE_MIN = 16


def _blocks(count: int):
    """(base, live, lanes) of the blocks that cover `count` rows: full blocks of LANES, then a
    padded one if WIDE_MIN rows or more are left, else those rows one at a time."""
    base = 0
    while base < count:
        live = min(LANES, count - base)
        if live >= WIDE_MIN:
            yield base, live, WIDE
        else:
            live = 1
            yield base, live, NARROW
        base += live


def _unsupported(what: str) -> NotImplementedError:
    return NotImplementedError(f"compiled engine: {what} is not supported; use it2exp.sim.simulate")


def _array(value) -> np.ndarray:
    return np.ascontiguousarray(value, dtype=float)


def _approximator_fields(approximator) -> dict:
    if type(approximator) is IT2Approximator:
        kind = IT2_EXACT if approximator.reducer in EXACT_METHODS else IT2_NIE_TAN
        weight = 0.5 if approximator.half else 1.0  # (24) with or without the 1/2
    elif type(approximator) is Type1Approximator:
        kind, weight = TYPE1, 1.0
    else:
        raise _unsupported(f"the approximator {type(approximator).__name__}")
    rules = approximator.rules
    shape = rules.centres.shape
    return dict(approximator=kind, weight=weight, centres=_array(rules.centres),
                delta=_array(np.broadcast_to(rules.delta, shape)), sigma=_array(np.broadcast_to(rules.sigma, shape)))


def evaluate_compiled(approximator, x, theta) -> tuple[np.ndarray, np.ndarray]:
    """approximator.evaluate(x, theta) (IT2Approximator or Type1Approximator) by the engine's
    kernel: the same values (..., K) and regressor (..., K, p), to the bit, one state after
    another. Inputs are validated as `evaluate` validates them."""
    fields = _approximator_fields(approximator)
    x, theta = _checked_evaluation(x, theta, approximator.n_inputs, approximator.n_params)
    leading = np.broadcast_shapes(x.shape[:-1], theta.shape[:-2])
    K, p = theta.shape[-2:]
    x_rows = _array(np.broadcast_to(x, leading + x.shape[-1:]).reshape(-1, x.shape[-1]))
    theta_rows = _array(np.broadcast_to(theta, leading + (K, p)).reshape(-1, K, p))
    values, regressor = np.empty((x_rows.shape[0], K)), np.empty((x_rows.shape[0], K, p))
    if x_rows.shape[0]:
        evaluate_batch(fields["approximator"], fields["weight"], x_rows, theta_rows, fields["centres"],
                       fields["delta"], fields["sigma"], numpy_loops(), values, regressor,
                       WIDE if x_rows.shape[0] >= WIDE_MIN else NARROW)
    return values.reshape(leading + (K,)), regressor.reshape(leading + (K, p))


def eiasc_compiled(f_lower, f_upper, y_left, y_right) -> tuple[np.ndarray, np.ndarray]:
    """it2exp.fuzzy.typereduce.eiasc by the engine's kernel: the same (yl, yr), to the bit,
    for the same arguments (validated as eiasc validates them, broadcasting over leading axes)."""
    y, lower, upper = _prepared(f_lower, f_upper, y_left, y_right)  # y: the two sides stacked on axis 0
    out = np.empty(y.shape[:-1])
    if out.size:
        eiasc_batch(_array(y).reshape(-1), _array(lower).reshape(-1), _array(upper).reshape(-1),
                    out.reshape(-1))
    return _ends(out)


def _nominal_fields(controller, N: int) -> dict:
    """F₀₁, G₀ (Remark 2): none, or the drift and input_gain of one plant with a kernel (their
    checked or unchecked forms: the same functions)."""
    drift, gain = controller.nominal_drift, controller.nominal_gain
    if drift is None and gain is None:
        return dict(nominal=False, nominal_kind=0, nominal_parameters=np.zeros((N, 1)))
    owner = getattr(drift, "__self__", None)
    if not (getattr(drift, "__func__", None) in (Plant.drift, Plant.drift_unchecked)
            and getattr(gain, "__func__", None) in (Plant.input_gain, Plant.input_gain_unchecked)
            and getattr(gain, "__self__", None) is owner):
        raise _unsupported("a nominal model other than one plant's drift and input_gain")
    return dict(nominal=True, nominal_kind=plant_kernel(owner, "nominal model"),
                nominal_parameters=pack_parameters(owner, N))


def _controller_fields(controller) -> dict:
    c = controller
    return dict(
        A_T=_array(c.A.T), B_T=_array(c.B.T), C=_array(c.C), K_C=_array(c.K_C), K_O_T=_array(c.K_O.T),
        P1_K_O=_array(c.P1 @ c.K_O), R_inv_T=_array(c.R_inv.T), gamma0=float(c.gamma0),
        gain1=float(c.adapt_sign * c.gamma1), gain2=float(c.adapt_sign * c.gamma2),  # (44), (45)
        D1=float(c.D1), D2=float(c.D2),
        threshold1=float(c.D1**2 * (1 - 1e-9)), threshold2=float(c.D2**2 * (1 - 1e-9)),  # project's sphere test
        compensators=bool(c.compensators), regularised=c.epsilon is not None,
        epsilon=0.0 if c.epsilon is None else float(c.epsilon))


def _delay_fields(plant, scenario, x0, dt: float) -> dict:
    channels = plant._checked_channels(scenario.delayed_channels)
    delay = scenario.delay
    if type(delay) is NoDelay:
        kind, amplitude, omega = NO_DELAY, 0.0, 0.0
    elif type(delay) is ConstantDelay:
        kind, amplitude, omega = CONSTANT_DELAY, float(delay.tau(0.0)), 0.0
    elif type(delay) is SinusoidalDelay:
        kind = SINUSOIDAL_ABS if delay.negative == "abs" else SINUSOIDAL_CLIP
        amplitude, omega = float(delay.amplitude), float(delay.omega)
    else:
        raise _unsupported(f"the delay {type(delay).__name__}")
    delayed = np.zeros(plant.m, dtype=np.bool_)
    delayed[list(channels)] = True
    size = HistoryBuffer(x0, dt, delay.max_delay).capacity if channels else 1
    return dict(delayed=delayed, delayed_any=bool(channels), delay_kind=kind, delay_amplitude=amplitude,
                delay_omega=omega, history_size=size)


def _backlash_fields(backlash) -> dict:
    if backlash is None:
        return dict(hysteresis=False, alpha=1.0, c=1.0, b1=0.0, w0=0.0)
    if any(np.ndim(v) for v in (backlash.alpha, backlash.c, backlash.b1, backlash.w0)):
        raise _unsupported("per-run backlash parameters")
    return dict(hysteresis=True, alpha=float(backlash.alpha), c=float(backlash.c), b1=float(backlash.b1),
                w0=float(backlash.w0))


def _disturbance_table(disturbance, dt: float, steps: int, N: int, m: int) -> np.ndarray:
    """d at t_k, t_k + dt/2 and t_k + dt for every step k (rows 3k, 3k + 1, 3k + 2), as sim evaluates it."""
    if disturbance is None:
        return np.zeros((0, N, m))
    table = np.empty((3 * steps + 1, N, m))  # assignment checks each d(t) is (N, m)
    for k in range(steps + 1):
        t = k * dt
        table[3 * k] = disturbance(t)
        if k < steps:
            table[3 * k + 1] = disturbance(t + 0.5 * dt)
            table[3 * k + 2] = disturbance(t + 1.0 * dt)
    return table


def _reference_table(reference, dt: float, steps: int) -> np.ndarray:
    """kernels.reference_table of `reference` (Reference.desired at the stage times)."""
    degrees = tuple(int(r) for r in reference.relative_degrees)
    m, top = len(degrees), max(degrees) + 1
    scale = np.zeros((m, top))
    for i, r in enumerate(degrees):
        a, w = reference.amplitude[i], reference.omega[i]
        scale[i, :r + 1] = [a * w**k for k in range(r + 1)]  # as Reference.derivative forms a ω^k
    shift = np.array([k * np.pi / 2 for k in range(top)])
    return reference_table(scale, shift, _array(reference.omega), _array(reference.phase), _array(reference.offset),
                           np.array(degrees, dtype=np.int64), dt, steps)


def _check_shapes(plant, controller, scenario, settings, x0, x_hat0, Theta0):
    """ValueError unless the arrays fit the plant and the approximator (the kernels index them
    unchecked)."""
    N, n, m, steps = x0.shape[0], plant.n, plant.m, int(settings.n_steps)
    expected = {"x0": (x0.shape, (N, n)), "x_hat0": (x_hat0.shape, (N, n)),
                "Theta0": (Theta0.shape, (N, m + m * m, controller.approximator.n_params)),
                "controller.C": (controller.C.shape, (n, m)),
                "approximator inputs": ((controller.approximator.n_inputs,), (n,)),
                "reference.relative_degrees": (tuple(scenario.reference.relative_degrees), tuple(plant.relative_degrees))}
    if scenario.noise is not None:
        expected["noise"] = (np.shape(scenario.noise), (steps + 1, N, m))
    for name, (got, want) in expected.items():
        if tuple(got) != tuple(want):
            raise ValueError(f"simulate_compiled: {name} has shape {tuple(got)}, expected {tuple(want)}")


def build_model(plant, controller, scenario, settings, x0, N: int, K: int, p: int) -> Model:
    """Every constant of the batch, checked to have a kernel, as a kernels.Model."""
    n, m = plant.n, plant.m
    steps = int(settings.n_steps)
    noise = np.zeros((0, N, m)) if scenario.noise is None else _array(scenario.noise)
    fields = dict(
        n=n, m=m, K=K, p=p, dt=float(settings.dt), n_steps=steps, record_every=int(settings.record_every),
        zoh=settings.method == "zoh", divergence_bound=float(settings.divergence_bound),
        plant_kind=plant_kernel(plant), plant_parameters=pack_parameters(plant, N),
        block_ends=np.cumsum(plant.relative_degrees).astype(np.int64) - 1,
        disturbed=scenario.disturbance is not None,
        disturbance=_disturbance_table(scenario.disturbance, float(settings.dt), steps, N, m),
        noisy=scenario.noise is not None, noise=noise,
        **_delay_fields(plant, scenario, x0, float(settings.dt)), **_backlash_fields(scenario.backlash),
        reference=_reference_table(scenario.reference, float(settings.dt), steps),
        **_controller_fields(controller), **_nominal_fields(controller, N),
        **_approximator_fields(controller.approximator), loops=numpy_loops())
    return Model(**fields)


def _outputs(N: int, T: int, n: int, m: int, K: int, p: int) -> Outputs:
    nan = lambda *shape: np.full(shape, np.nan)  # noqa: E731
    return Outputs(y=nan(N, T, m), u=nan(N, T, m), u_applied=nan(N, T, m), x=nan(N, T, n), x_hat=nan(N, T, n),
                   theta0_hat=nan(N, T), theta1_norm=nan(N, T), theta2_norm=nan(N, T),
                   diverged=np.zeros(N, dtype=np.bool_), diverged_time=nan(N), Theta_final=np.empty((N, K, p)))


def simulate_compiled(plant, controller, scenario, settings, x0: np.ndarray, x_hat0: np.ndarray,
                      Theta0: np.ndarray, theta0_hat0=None) -> Result:
    """it2exp.sim.simulate computed by numba kernels (see the package docstring).

    x0, x_hat0: (N, n); Theta0: (N, K, p); theta0_hat0: (N,) (default 0).
    NotImplementedError names a part of the loop with no kernel.
    """
    N, n = x0.shape
    _, K, p = Theta0.shape
    md = build_model(plant, controller, scenario, settings, x0, N, K, p)
    _check_shapes(plant, controller, scenario, settings, x0, x_hat0, Theta0)
    theta0_hat0 = np.zeros(N) if theta0_hat0 is None else theta0_hat0
    X0 = np.ascontiguousarray(np.concatenate([x0, x_hat0, np.asarray(theta0_hat0, dtype=float)[:, None],
                                              Theta0.reshape(N, -1)], axis=1), dtype=float)
    T = md.n_steps // md.record_every + 1
    out = _outputs(N, T, n, plant.m, K, p)
    for base, live, lanes in _blocks(N):
        run_block(md, X0, out, base, live, lanes)
    k = np.arange(T) * md.record_every  # the recorded steps
    t = k * md.dt
    y_ref = md.reference[3 * k][:, list(plant.output_indices)]  # Reference.output(t_k): y_i,m in x_d
    return Result(t=t, y_ref=y_ref, y=out.y, u=out.u, u_applied=out.u_applied, x=out.x, x_hat=out.x_hat,
                  theta0_hat=out.theta0_hat, theta1_norm=out.theta1_norm, theta2_norm=out.theta2_norm,
                  diverged=out.diverged, diverged_time=out.diverged_time, Theta_final=out.Theta_final)
