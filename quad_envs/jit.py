"""numba's settings for the compiled loops of the simulator and the task, in one place.

Every loop is compiled once per machine and cached beside the sources (``cache=True``: a later process loads it in
about 0.3 s), with NumPy's error model (a division by zero gives inf or NaN, as the numpy code it replaces). The
integrator's and the task's loops run with fast-math flags that keep non-finite values visible (no ``nnan`` or
``ninf``: a crashed state must stay non-finite to be caught); the controller and the wind run without them.
"""

import numba as nb

#: reassociation, contraction, reciprocals, no signed zeros, approximate functions; not nnan / ninf
FASTMATH = {"reassoc", "contract", "arcp", "nsz", "afn"}

#: a compiled loop with :data:`FASTMATH`
fast_jit = nb.njit(cache=True, error_model="numpy", fastmath=FASTMATH)
#: a helper inlined into the loops that call it, with :data:`FASTMATH`
fast_inline = nb.njit(cache=True, error_model="numpy", inline="always", fastmath=FASTMATH)
#: a compiled loop without fast-math
exact_jit = nb.njit(cache=True, error_model="numpy")
#: an inlined helper without fast-math
exact_inline = nb.njit(cache=True, error_model="numpy", inline="always")
