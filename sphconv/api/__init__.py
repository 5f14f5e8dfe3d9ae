"""The public Python API: validate in Python once, then call a jitted routine with plain
arrays, whatever the dimension.

    >>> import numpy as np, sphconv
    >>> x, vol = sphconv.make_particles("nodes", 0.0, 2.0, 0.1)
    >>> res = sphconv.gradient("rk2", x, vol, (x - 1) ** 2, h=0.3)
    >>> float(np.max(np.abs(res.grad - 2 * (x - 1)))) < 1e-10
    True
    >>> x2, vol2 = sphconv.make_particles("nodes", 0.0, 1.0, 0.1, dim=2)
    >>> f2 = (x2[:, 0] - 0.5) ** 2 + x2[:, 0] * x2[:, 1]
    >>> res2 = sphconv.gradient("rk2", x2, vol2, f2, h=0.13)
    >>> exact = np.stack([2 * (x2[:, 0] - 0.5) + x2[:, 1], x2[:, 0]], axis=1)
    >>> float(np.max(np.abs(res2.grad - exact))) < 1e-10
    True

Contract
--------
``prepare`` validates the particles, ``h`` and the kernel once and returns one
``Prepared``; the engine is chosen there, by the shape of x (shape (n,): the line
engine on sorted windows; shape (n, d), d = 1, 2, 3: the cells engine on a cell list).
``run_prepared`` and ``bind`` evaluate any method, field and ``cond_limit`` on it and
check only those; ``gradient`` is ``prepare`` plus one evaluation; ``evaluate_into`` is
the one call of a routine in sphconv (no validation, no allocation: what a timed loop
runs).  Every input refused raises ValueError naming the argument and what is allowed.
Results are a ``GradientResult`` in the caller's order, whatever the engine.

    >>> prep = sphconv.prepare(x, vol, h=0.3)
    >>> a = sphconv.api.run_prepared("rk2", prep, np.sin(x))
    >>> bool(np.array_equal(a.grad, sphconv.gradient("rk2", x, vol, np.sin(x), 0.3).grad))
    True

Modules
-------
* ``prepared``  ``Prepared``, ``Windows``, ``prepare`` and the particle checks;
* ``evaluate``  ``gradient``, ``run_prepared``, ``bind``, ``BoundCall``,
                ``evaluate_into``, ``kernel_sums``, ``DEFAULT_COND_LIMIT``;
* ``result``    ``GradientResult``;
* ``checks``    the jitted one-pass input scans and the overflow flags;
* ``policy``    what a study does with flagged particles (``POLICIES``).

Exports ``gradient``, ``prepare``, ``run_prepared``, ``bind``, ``evaluate_into``,
``BoundCall``, ``Prepared``, ``Windows``, ``GradientResult``, ``kernel_sums``,
``DEFAULT_COND_LIMIT`` and ``MAX_COORD``.
"""
from sphconv.api.evaluate import (DEFAULT_COND_LIMIT, BoundCall, bind, evaluate_into, gradient,
                                  kernel_sums, run_prepared)
from sphconv.api.prepared import MAX_COORD, Prepared, Windows, prepare
from sphconv.api.result import GradientResult

__all__ = ["gradient", "prepare", "run_prepared", "bind", "evaluate_into", "BoundCall",
           "Prepared", "Windows", "GradientResult", "kernel_sums", "DEFAULT_COND_LIMIT",
           "MAX_COORD"]
