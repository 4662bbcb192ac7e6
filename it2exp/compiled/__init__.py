"""A numba engine for the closed loop: `simulate_compiled` computes what it2exp.sim.simulate
computes (same arguments, same Result), fast (benchmarks/bench_closed_loop.py);
`evaluate_compiled` an approximator's `evaluate` and `eiasc_compiled` the EIASC type
reducer of it2exp.fuzzy.typereduce, each to the bit (benchmarks/bench_fuzzy.py).

Supported: every plant of it2exp.plants (the table in plants.py), the IT2 approximator with
any reducer (exact or Nie-Tan, with or without the 1/2 of (24)) and the type-1 one, the
iait2f and baseline laws, Tikhonov or plain gain inversion, a zero or exact nominal model
(a plant's drift and input_gain), no / constant / sinusoidal delay on any channels,
backlash hysteresis with scalar parameters, any disturbance callable (tabulated at the
stage times) and held measurement noise, rk4 and zoh, projection, divergence freezing and
record_every. Anything else raises NotImplementedError naming it.

Agreement with the numpy reference is to the bit on this machine (every dataset of the
paper's 12 cells over 20 s): the kernels repeat numpy's operations in numpy's order, call
numpy's own exp, expm1 and power loops, and reproduce OpenBLAS's 2×2 solve (kernels.py).
A CPU whose OpenBLAS kernels round the solve differently would leave last-bit
differences, which loops near divergence amplify (see tests/test_compiled.py).

Runs are simulated in blocks of 64 lanes (several times faster a run than one at a time),
fewer than 16 left over one at a time; a run's bits do not depend on its block. The block
kernel releases the GIL, so calls from several threads run in parallel (the runner's
workers are threads of one process for this engine). The
kernels are compiled on first use, once per width (a few minutes each; about 1 s to load
after that) and cached on disk (numba's cache, in it2exp/compiled/__pycache__ or
NUMBA_CACHE_DIR). Where the CPU has AVX-512 they are compiled for 512-bit vectors
(`_target`; IT2EXP_VECTOR_BITS=256 keeps LLVM's default of 256), which changes no bit.

A non-finite stage state propagates NaN and the run is marked diverged at the end of
that step, as in `simulate` (whose hot loop uses the unvalidated forms).
"""
from ._target import configure_vector_width

configure_vector_width()  # before numba's code generator exists: see _target

from .engine import eiasc_compiled, evaluate_compiled, simulate_compiled  # noqa: E402

__all__ = ["eiasc_compiled", "evaluate_compiled", "simulate_compiled"]
