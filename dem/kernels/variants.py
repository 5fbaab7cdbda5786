"""Serial twins of the parallel kernels, for small systems where thread wake-up costs more
than it saves (a prange region costs ~20-40 us here, a 100-particle step ~5 us).

``serial_copy`` compiles the same Python source again without ``parallel`` under its own
name (so the on-disk caches do not collide), optionally resolving some globals to other
(serial) kernels.
"""

from __future__ import annotations

import types

from numba import njit


def serial_copy(dispatcher, replace: dict | None = None, suffix: str = "_serial"):
    """A ``njit(cache=True, nogil=True)`` copy of a numba dispatcher's Python function
    (``fastmath`` and ``error_model`` as the original's)."""
    f = dispatcher.py_func
    glb = f.__globals__ if not replace else {**f.__globals__, **replace}
    g = types.FunctionType(f.__code__, glb, f.__name__ + suffix, f.__defaults__, f.__closure__)
    g.__qualname__ = f.__qualname__ + suffix
    g.__module__ = f.__module__
    g.__doc__ = f.__doc__
    opts = {k: dispatcher.targetoptions[k] for k in ("fastmath", "error_model")
            if k in dispatcher.targetoptions}
    return njit(cache=True, nogil=True, **opts)(g)
