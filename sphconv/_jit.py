"""The one place that sets Numba's options for every jitted function of sphconv.

* ``cache=True``: compiled code is written to Numba's cache (``NUMBA_CACHE_DIR``, else
  ``__pycache__`` beside the source) and loaded by later processes;
* ``error_model="numpy"``: a division by zero gives inf or NaN as in NumPy instead of
  raising (the routines detect and flag those particles themselves), and the division
  needs no zero check, so loops vectorise;
* ``fastmath=False``: IEEE arithmetic, no reassociation or FMA contraction, so results
  are the same at every thread count and on every x86-64 CPU.  Never turn it on: the
  bit-identity tests and the committed results depend on it.

``inline=True`` marks small helpers that are inlined at Numba's IR level into their
callers (``inline="always"``): needed where a helper takes another jitted function as an
argument (the accumulator of a sweep), so the caller can still be cached.
"""
from __future__ import annotations

from numba import njit

__all__ = ["jit", "OPTIONS"]

OPTIONS = {"cache": True, "error_model": "numpy", "fastmath": False}


def jit(fn=None, *, parallel: bool = False, inline: bool = False):
    """Decorator: ``@jit``, ``@jit(parallel=True)`` or ``@jit(inline=True)``."""
    opts = dict(OPTIONS)
    if parallel:
        opts["parallel"] = True
    if inline:
        opts["inline"] = "always"
    deco = njit(**opts)
    return deco(fn) if fn is not None else deco
