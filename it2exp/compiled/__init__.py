"""The engine: the closed loop written once (loop.py, numba-compiled), assembled into one
kernel per plant class and controller law (kernel.py), and its Python side (engine.py:
`simulate` for a batch of runs, `build` for preflight, `evaluate` for the fuzzy systems
alone).

Supported: any plant plug-in (a subclass of it2exp.plants.Plant) and any controller
plug-in (it2exp.control.plugins.ControllerPlugin), among them
the IT2 approximator with any reducer (every exact one computes the same exact switch
points; Nie–Tan its mid-firing basis), with or without the 1/2 of (24), and the type-1 one;
the iait2f and baseline laws (with or without the Ĝ projection of errata 9b), the
comparators pd, computed_torque, slotine_li (the arms) and sliding_mode (relative degree 2),
Tikhonov or plain gain inversion, a zero or exact nominal model
(a plant's drift and input_gain), no / constant / sinusoidal delay on any channels, backlash
hysteresis with scalar parameters, any disturbance callable (tabulated at the stage times),
held measurement noise, rk4 and zoh, projection, divergence freezing and record_every.
Anything else raises UnsupportedError naming the config key.

A kernel is compiled on first use (once per machine and source of its modules, under a
file lock so that concurrent workers wait for one compile), and cached on disk by numba
(kernel.kernel_dir(); the shared parts in it2exp/compiled/__pycache__, or NUMBA_CACHE_DIR). `NUMBA_DISABLE_JIT=1` runs the same
functions as plain Python, for debugging.
"""
from .engine import UnsupportedError, build, evaluate, simulate

__all__ = ["UnsupportedError", "build", "evaluate", "simulate"]
