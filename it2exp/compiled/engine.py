"""`simulate`: the closed loop of loop.py for a batch of runs, from the core's Python objects.

The Python side turns plant, controller, scenario and settings into the loop's constants
(`Model`, `Controller`), refusing with `UnsupportedError` anything the loop does not
implement (before any work: `build` is what preflight calls), tabulates the reference and
d(t) at the RK4 stage times, runs the batch in blocks of up to `BLOCK` lanes and returns the
traces as an it2exp.sim.Result.
"""
from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import os
import sys
import threading
import types
from collections import namedtuple

import numpy as np

from ..delay import ConstantDelay, HistoryBuffer, NoDelay, SinusoidalDelay
from ..fuzzy.approximator import IT2Approximator, Type1Approximator
from ..fuzzy.typereduce import EXACT_METHODS
from ..options import Firing, Method, NegativeDelay
from ..sim import Result
from . import kernel, loop


class UnsupportedError(ValueError):
    """A part of the loop the engine does not implement; `key` names the config key."""

    def __init__(self, key: str, what: str):
        super().__init__(f"{what} is not supported by the engine")
        self.key = key

# Runs advanced together, one per lane: wide enough for the vector units, small enough that
# a block's working set stays in the L2 cache.
BLOCK = 64
# Steps per call of loop.run_block: a progress report every ~0.1 s of a block's work.
CHUNK = 250

# The loop's kernel for each policy of a sinusoidal delay (the loop's ids are its own
# constants, in loop.py: numba's on-disk cache is invalidated by that file alone).
SINUSOIDAL_KERNELS = {NegativeDelay.abs: loop.SINUSOIDAL_ABS, NegativeDelay.clip: loop.SINUSOIDAL_CLIP}
# The integration methods the loop implements (Model.zoh holds u over the step; else RK4
# with the law at every stage).
LOOP_METHODS = (Method.rk4, Method.zoh)

Model = namedtuple("Model", (
    "dt", "n_steps", "record_every", "zoh", "divergence_bound", "block_ends", "outputs", "delayed", "delayed_any", "delay_kind", "delay_amplitude", "delay_omega",
    "hysteresis", "alpha", "c", "b1", "w0",
    "reference",  # [x_d, y_m^(r)] at t_k, t_k + dt/2, t_k + dt (rows 3k, 3k + 1, 3k + 2)
    "disturbance",  # d at the same rows, (rows, N, m), or (0, N, m)
    "noise"))  # measurement noise on y held over step k, (n_steps + 1, N, m), or (0, N, m)
Controller = namedtuple("Controller", (
    "n", "m", "K", "p", "A", "B", "C", "K_C", "K_O", "P1_K_O", "R_inv", "gamma0", "gain1", "gain2",
    "D1", "D2", "split", "compensators", "regularised", "epsilon", "has_nominal", "g_min", "state_feedback",
    "gains", "params",
    "approximator", "weight", "centres", "delta", "sigma", "log_firing"))
Scratch = namedtuple("Scratch", (
    "lower", "upper", "ys", "scan", "switch", "values", "regressor", "F_hat", "G_hat", "e_y", "robust", "theta0_term", "v", "applied",
    "u", "u_hold", "w", "v_last", "w_last", "y", "y_measured", "solve", "F", "G", "F_delayed", "G_delayed",
    "x_delayed", "x0", "plant_P", "nominal_P", "Y", "history_x", "history_v", "history_count",
    "stages", "X_stage", "X_new", "integrals"))


def _array(value) -> np.ndarray:
    """A writable C-contiguous float copy: numba types a read-only array apart, and one
    type for every config keeps one compiled specialisation."""
    return np.array(value, dtype=float, order="C")


def _approximator_fields(approximator, n: int = 0) -> dict:
    """The loop's approximator constants; for no approximator (a comparator, which never
    calls `approximate`), empty rule tables of the same array types (n: the state size)."""
    if approximator is None:
        return dict(approximator=-1, weight=1.0, centres=np.zeros((0, n)), delta=np.zeros((0, n)), sigma=np.ones((0, n)),
                    log_firing=False)
    if type(approximator) is IT2Approximator:
        kind = loop.IT2_EXACT if approximator.reducer in EXACT_METHODS else loop.IT2_NIE_TAN
        weight = 0.5 if approximator.half else 1.0  # (24) with or without the 1/2
    elif type(approximator) is Type1Approximator:
        kind, weight = loop.TYPE1, 1.0
    else:
        raise UnsupportedError("approximator.kind", f"the approximator {type(approximator).__name__}")
    rules = approximator.rules
    shape = rules.centres.shape
    return dict(approximator=kind, weight=weight, centres=_array(rules.centres),
                delta=_array(np.broadcast_to(rules.delta, shape)), sigma=_array(np.broadcast_to(rules.sigma, shape)),
                log_firing=rules.normalisation == Firing.log_sum_exp)  # errata 11


def coefficient_records(plant, N: int) -> np.ndarray:
    """The plant's kernel coefficients (`Plant.kernel_coefficients`) as N records, one per
    run (a float is repeated N times), the `k` its definition reads by name."""
    columns = plant.kernel_coefficients(types.SimpleNamespace(**plant.params))
    records = np.zeros(N, dtype=[(name, float) for name in columns]).view(np.recarray)  # k.a1 in Python too
    for name, value in columns.items():
        records[name] = np.broadcast_to(np.asarray(value, dtype=float), (N,))
    return records


def _params_record(params) -> np.ndarray:
    """A controller plug-in's Params as one record (c.params[0].<name>); a dummy field for none."""
    fields = {} if params is None else {f.name: float(getattr(params, f.name)) for f in dataclasses.fields(params)}
    fields = fields or {"none": 0.0}
    record = np.zeros(1, dtype=[(name, float) for name in fields]).view(np.recarray)
    for name, value in fields.items():
        record[name] = value
    return record


def controller_constants(controller, n: int, K: int, p: int, plant) -> Controller:
    c = controller
    if c.g_min and c.m > 2:
        raise UnsupportedError("controller.g_min", f"the G_hat projection for m = {c.m} > 2 outputs")
    fuzzy = c.fuzzy
    return Controller(
        n=n, m=c.m, K=K, p=p, A=_array(c.A), B=_array(c.B), C=_array(c.C), K_C=_array(c.K_C), K_O=_array(c.K_O),
        P1_K_O=_array(c.P1 @ c.K_O), R_inv=_array(c.R_inv), gamma0=float(c.gamma0),
        gain1=float(c.adapt_sign * c.gamma1), gain2=float(c.adapt_sign * c.gamma2),  # (44), (45), errata 2
        # the fuzzy law's balls (46)–(47) hold Θ₁ (the first m·p) and Θ₂; Slotine–Li's â has none
        D1=float(c.D1) if fuzzy else np.inf, D2=float(c.D2) if fuzzy else np.inf,
        split=c.m * p if fuzzy else K * p, compensators=bool(c.compensators), regularised=c.epsilon is not None,
        epsilon=0.0 if c.epsilon is None else float(c.epsilon), has_nominal=c.nominal is not None,
        g_min=float(c.g_min), state_feedback=bool(c.state_feedback),
        gains=np.zeros(0) if c.gains is None else _array(c.gains), params=_params_record(c.params),
        **_approximator_fields(c.approximator, n))


def _delay_fields(plant, scenario) -> dict:
    delay = scenario.delay
    if type(delay) is NoDelay:
        kind, amplitude, omega = loop.NO_DELAY, 0.0, 0.0
    elif type(delay) is ConstantDelay:
        kind, amplitude, omega = loop.CONSTANT_DELAY, float(delay.tau(0.0)), 0.0
    elif type(delay) is SinusoidalDelay:
        kind = SINUSOIDAL_KERNELS[delay.negative]
        amplitude, omega = float(delay.amplitude), float(delay.omega)
    else:
        raise UnsupportedError("delay.kind", f"the delay {type(delay).__name__}")
    delayed = np.zeros(plant.m, dtype=np.bool_)
    delayed[list(scenario.delayed_channels)] = True
    return dict(delayed=delayed, delayed_any=bool(delayed.any()), delay_kind=kind, delay_amplitude=amplitude, delay_omega=omega)


def _backlash_fields(backlash) -> dict:
    if backlash is None:
        return dict(hysteresis=False, alpha=1.0, c=1.0, b1=0.0, w0=0.0)
    if any(np.ndim(v) for v in (backlash.alpha, backlash.c, backlash.b1, backlash.w0)):
        raise UnsupportedError("hysteresis", "per-run backlash parameters")
    return dict(hysteresis=True, alpha=float(backlash.alpha), c=float(backlash.c), b1=float(backlash.b1),
                w0=float(backlash.w0))


def stage_times(dt: float, steps: int) -> np.ndarray:
    """t_k, t_k + dt/2, t_k + dt for every step k (rows 3k, 3k + 1, 3k + 2; the last row t_N)."""
    k = np.arange(3 * steps + 1) // 3
    return k * dt + np.array([0.0, 0.5, 1.0])[np.arange(3 * steps + 1) % 3] * dt


def _reference_table(reference, times: np.ndarray) -> np.ndarray:
    """[x_d (n), y_m^(r) (m)] of Reference.desired at each time (rows)."""
    columns = [[], []]
    for i, r in enumerate(reference.relative_degrees):
        for k in range(r + 1):
            a, w = reference.amplitude[i], reference.omega[i]
            value = a * w**k * np.sin(w * times + reference.phase[i] + k * np.pi / 2) + (reference.offset[i] if k == 0 else 0.0)
            columns[k == r].append(value)
    return np.ascontiguousarray(np.stack(columns[0] + columns[1], axis=1))


def _disturbance_table(disturbance, times: np.ndarray, N: int, m: int) -> np.ndarray:
    if disturbance is None:
        return np.zeros((0, N, m))
    table = np.empty((times.size, N, m))  # assignment checks each d(t) is (N, m)
    for row, t in enumerate(times):
        table[row] = disturbance(t)
    return table


def build(plant, controller, scenario, settings, N: int, K: int, p: int) -> tuple[Model, Controller]:
    """The loop's constants for a batch of N runs; UnsupportedError for what it cannot run."""
    steps = int(settings.n_steps)
    if settings.method not in LOOP_METHODS:
        raise UnsupportedError("sim.method", f"the method {settings.method!r}")
    times = stage_times(float(settings.dt), steps)
    noise = np.zeros((0, N, plant.m)) if scenario.noise is None else _array(scenario.noise)
    md = Model(dt=float(settings.dt), n_steps=steps, record_every=int(settings.record_every),
               zoh=settings.method == Method.zoh, divergence_bound=float(settings.divergence_bound),
               block_ends=np.cumsum(plant.relative_degrees).astype(np.int64) - 1,
               outputs=np.asarray(plant.output_indices, dtype=np.int64),
               **_delay_fields(plant, scenario), **_backlash_fields(scenario.backlash),
               reference=_reference_table(scenario.reference, times),
               disturbance=_disturbance_table(scenario.disturbance, times, N, plant.m), noise=noise)
    return md, controller_constants(controller, plant.n, K, p, plant)


def _scratch(md: Model, c: Controller, plant_P, nominal_P, x0, history_size: int, size: int) -> Scratch:
    L, n, m, M = x0.shape[1], c.n, c.m, c.centres.shape[0]
    z = lambda *shape: np.zeros(shape)  # noqa: E731
    return Scratch(
        lower=z(M, L), upper=z(M, L), ys=z(M, L), scan=z(5, L), switch=np.full((2 * c.K, L), np.nan), values=z(c.K, L), regressor=z(c.K * c.p, L), F_hat=z(m, L), G_hat=z(m, m, L),
        e_y=z(m, L), robust=z(m, L), theta0_term=z(m, L), v=z(m, L), applied=z(m, L), u=z(m, L), u_hold=z(m, L),
        w=z(m, L), v_last=z(m, L), w_last=z(m, L), y=z(m, L), y_measured=z(m, L), solve=z(m, m + 1),
        F=z(m, L), G=z(m, m, L), F_delayed=z(m, L), G_delayed=z(m, m, L), x_delayed=z(n, L), x0=x0,
        plant_P=plant_P, nominal_P=nominal_P, Y=z(m, c.K * c.p), history_x=z(history_size, n, L), history_v=z(history_size, n, L),
        history_count=np.zeros(1, dtype=np.int64), stages=z(4, size, L), X_stage=z(size, L), X_new=z(size, L),
        integrals=z(2 * m, L))


def _check_shapes(plant, controller, scenario, settings, x0, x_hat0, Theta0):
    """ValueError unless the arrays fit the plant and the approximator (the loop indexes them
    unchecked)."""
    N, n, m, steps = x0.shape[0], plant.n, plant.m, int(settings.n_steps)
    expected = {"x0": (x0.shape, (N, n)), "x_hat0": (x_hat0.shape, (N, n)),
                "controller.C": (controller.C.shape, (n, m)),
                "reference.relative_degrees": (tuple(scenario.reference.relative_degrees), tuple(plant.relative_degrees))}
    if controller.approximator is not None:
        expected["Theta0"] = (Theta0.shape, (N, m + m * m, controller.approximator.n_params))
        expected["approximator inputs"] = ((controller.approximator.n_inputs,), (n,))
    if scenario.noise is not None:
        expected["noise"] = (np.shape(scenario.noise), (steps + 1, N, m))
    for name, (got, want) in expected.items():
        if tuple(got) != tuple(want):
            raise ValueError(f"simulate: {name} has shape {tuple(got)}, expected {tuple(want)}")


TRACE_ROWS = ("y", "u", "u_applied", "x", "x_hat", "theta0_hat", "theta1_norm", "theta2_norm")


def simulate(plant, controller, scenario, settings, x0: np.ndarray, x_hat0: np.ndarray,
             Theta0: np.ndarray, theta0_hat0=None, progress=None) -> Result:
    """N closed loops for settings.n_steps steps of settings.dt (loop.run_block).

    x0, x_hat0: (N, n); Theta0: (N, K, p); theta0_hat0: (N,) (default 0). A run's numbers
    do not depend on the other runs of the batch or on its block. progress: called (from
    this thread) with the runs' worth of work done after every CHUNK steps of a block; the
    calls of one simulate add up to N."""
    N, n = x0.shape
    _, K, p = Theta0.shape
    m = plant.m
    md, c = build(plant, controller, scenario, settings, N, K, p)
    _check_shapes(plant, controller, scenario, settings, x0, x_hat0, Theta0)
    theta0_hat0 = np.zeros(N) if theta0_hat0 is None else np.asarray(theta0_hat0, dtype=float)
    X0 = np.concatenate([x0, x_hat0, theta0_hat0[:, None], Theta0.reshape(N, -1)], axis=1).astype(float)
    plant_P = coefficient_records(plant, N)
    nominal = plant if controller.nominal is None else controller.nominal  # F₀₁, G₀ (Remark 2)
    nominal_P = coefficient_records(nominal, N)
    run_block = kernel.entry(type(plant), controller.law).run_block
    history_size = HistoryBuffer(x0, md.dt, scenario.delay.max_delay).capacity if md.delayed_any else 1
    T = md.n_steps // md.record_every + 1
    widths = dict(zip(TRACE_ROWS, (m, m, m, n, n, 1, 1, 1)))  # the rows of loop.record, in order
    ends = dict(zip(TRACE_ROWS, np.cumsum(list(widths.values()))))
    out = {name: np.empty((N, T, width)) for name, width in widths.items()}
    diverged = np.zeros(N, dtype=np.bool_)
    diverged_time = np.full(N, np.nan)
    Theta_final = np.empty((N, K, p))
    integrals = np.empty((N, 2 * m))
    for base in range(0, N, BLOCK):
        runs = np.arange(base, min(N, base + BLOCK))
        X = np.ascontiguousarray(X0[runs].T)
        ws = _scratch(md, c, plant_P[runs], nominal_P[runs],
                      np.ascontiguousarray(x0[runs].T), history_size, X.shape[0])
        trace = np.full((T, ends[TRACE_ROWS[-1]], runs.size), np.nan)
        alive = np.ones(runs.size, dtype=np.bool_)
        block_time = np.full(runs.size, np.nan)
        _ready(run_block, (md, c, runs, X, ws, trace, alive, block_time, 0, 0))
        for k_start in range(0, md.n_steps + 1, CHUNK):
            k_end = min(k_start + CHUNK, md.n_steps + 1)
            running = run_block(md, c, runs, X, ws, trace, alive, block_time, k_start, k_end)
            if progress is not None:  # runs' worth of steps done (all of them once every lane stopped)
                progress(runs.size * ((k_end if running else md.n_steps + 1) - k_start) / (md.n_steps + 1))
            if not running:
                break
        for name, width in widths.items():  # (T, rows, L) -> each dataset's (L, T, width), one copy
            out[name][runs] = trace[:, ends[name] - width:ends[name]].transpose(2, 0, 1)
        diverged[runs], diverged_time[runs] = ~alive, block_time
        Theta_final[runs] = X[2 * n + 1:].T.reshape(runs.size, K, p)
        integrals[runs] = np.where(alive[:, None], ws.integrals.T, np.nan)  # a diverged run has none
    for name in ("theta0_hat", "theta1_norm", "theta2_norm"):
        out[name] = out[name][:, :, 0]
    k = np.arange(T) * md.record_every
    y_ref = md.reference[3 * k][:, list(plant.output_indices)]  # Reference.output(t_k): y_i,m in x_d
    return Result(t=k * md.dt, y_ref=y_ref, diverged=diverged, diverged_time=diverged_time,
                  Theta_final=Theta_final, iae=integrals[:, :m], iau=integrals[:, m:], **out)


def _is_user(obj) -> bool:
    return not obj.__module__.startswith("it2exp.")


def _numba_reason(exc: Exception) -> str:
    """numba's first informative line of a failed compile (past its pipeline header)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    useful = [line for line in lines if not line.startswith(("Failed in", "\x1b"))]
    return (useful or lines or [type(exc).__name__])[0][:300]


def check_compiles(plant, controller, scenario, settings, x0, x_hat0, Theta0) -> None:
    """Compile the kernel of a plant or a law of the user's (built-in ones are tested) by one
    stage at x(0), unless this source of it compiled before (its cache exists);
    UnsupportedError naming the function numba could not compile."""
    from numba.core.errors import NumbaError

    if not (_is_user(type(plant)) or _is_user(controller.law)) or kernel.compiled_before(type(plant), controller.law):
        return
    definition = type(plant).drift_and_gain
    try:
        k = coefficient_records(plant, 1)
        F, G = np.zeros((plant.m, 1)), np.zeros((plant.m, plant.m, 1))
        kernel.STANDALONE(definition)(np.ascontiguousarray(x0[:1].T)[:, 0], k[0], F[:, 0], G[:, :, 0])
    except NumbaError as exc:
        raise UnsupportedError("plant._target_", f"{definition.__qualname__} (numba cannot compile it: "
                               f"{_numba_reason(exc)})") from None
    try:
        simulate(plant, controller, scenario, dataclasses.replace(settings, n_steps=0), x0, x_hat0, Theta0)
    except NumbaError as exc:
        raise UnsupportedError("controller._target_", f"{controller.law.__qualname__} (numba cannot compile "
                               f"it into the loop: {_numba_reason(exc)})") from None


def evaluate(approximator, x, theta) -> tuple[np.ndarray, np.ndarray]:
    """approximator.evaluate(x, theta) by the loop's `approximate`: values (..., K) and
    regressor (..., K, p) (validated as `evaluate` validates its inputs)."""
    if approximator is None:
        raise UnsupportedError("approximator.kind", "evaluating no approximator")
    fields = _approximator_fields(approximator)  # refuses a class the loop has no code for
    x, theta = approximator.checked_inputs(x, theta)
    leading = np.broadcast_shapes(x.shape[:-1], theta.shape[:-2])
    K, p = theta.shape[-2:]
    n = x.shape[-1]
    x_rows = np.broadcast_to(x, leading + (n,)).reshape(-1, n)
    theta_rows = np.broadcast_to(theta, leading + (K, p)).reshape(-1, K * p)
    X = np.ascontiguousarray(np.concatenate([x_rows, theta_rows], axis=1).T)
    L, M = X.shape[1], fields["centres"].shape[0]
    values, regressor = np.empty((K, L)), np.empty((K * p, L))
    if L:
        loop.approximate(fields["approximator"], fields["weight"], X, 0, n, K, p, fields["centres"], fields["delta"],
                         fields["sigma"], fields["log_firing"], np.empty((M, L)), np.empty((M, L)), values, regressor, np.empty((M, L)), np.empty((5, L)),
                         np.full((2 * K, L), np.nan))
    return values.T.reshape(leading + (K,)), regressor.T.reshape(leading + (K, p))


_READY: set = set()
_READY_LOCK = threading.Lock()


def _ready(run_block, args) -> None:
    """Compile the kernel, or load it from numba's cache, once in this process, under a
    file lock beside it: two workers (threads, or the processes of a joblib sweep) never
    compile one kernel at the same time. `args`: a block's arguments with no step to take.
    A compile (a cache load takes about a second) announces itself on stderr."""
    with _READY_LOCK:
        if run_block in _READY:
            return
        notice = threading.Timer(3.0, lambda: print(
            f"it2exp: compiling the closed loop ({run_block.__module__}) for this CPU, once per machine and "
            "source of its plug-ins: about 30 s", file=sys.stderr, flush=True))
        notice.daemon = True
        notice.start()
        try:
            with _compile_lock(run_block):
                run_block(*args)
        finally:
            notice.cancel()
        _READY.add(run_block)


@contextlib.contextmanager
def _compile_lock(run_block):
    cache = getattr(run_block, "_cache", None)
    directory = getattr(cache, "_cache_path", None)
    if directory is None:  # NUMBA_DISABLE_JIT=1: nothing to compile
        yield
        return
    os.makedirs(directory, exist_ok=True)
    with open(os.path.join(directory, f"{run_block.__module__.rpartition('.')[2]}.lock"), "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)  # released when the file closes, or the process dies
        yield
