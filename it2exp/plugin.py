"""What a plug-in (a plant or a controller of the user's, or a built-in one) is written with.

A plant is a subclass of `it2exp.plants.Plant` whose static method ``drift_and_gain``
states F and G of (10) once; a controller is a subclass of
`it2exp.control.plugins.ControllerPlugin` whose static method ``law`` states its law
once. Both are plain Python that numba compiles into the closed loop
(it2exp.compiled.kernel) and that the numpy building blocks call as it is. A helper such
a function calls is marked `jitable`: plain Python when called from Python, compiled
inline when called from the loop. A law is marked `kernel_function`: it is compiled
into the loop of each plant it runs on, where it may call `plant_lanes` (the plant's F,
G in every lane) and `plant_regressor`. See docs/extending.md.
"""
from __future__ import annotations

from numba.extending import register_jitable

# IEEE division (inf/NaN, not ZeroDivisionError), as everywhere in the loop: a diverging
# run must not stop its block.
jitable = register_jitable(error_model="numpy", _nrt=False)



def kernel_function(fn):
    """Mark `fn` (plain Python) as part of a kernel: it2exp.compiled.kernel compiles a copy
    of it per plant and controller, with the plug-ins bound to the hook names it calls."""
    fn.kernel_function = True
    return fn


__all__ = ["jitable", "kernel_function"]
