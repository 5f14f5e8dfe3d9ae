"""What to do with particles whose correction is singular or ill-conditioned.

Contract
--------
``POLICIES``:

* ``nan``       (default) the gradient stays NaN there and is counted;
* ``fallback``  the particle takes the gradient of the next lower-order method
                (``FALLBACK``: rk_p -> rk_{p-1} ... -> rk0, kgc -> sph_diff,
                cgck -> rk0), repeated until it is finite; counted, and the
                methods used are recorded;
* ``lstsq``     reproducing kernels only: the minimum-norm least-squares solution
                of the moment system, singular values at or below
                ``s_max / cond_limit`` dropped (jitted, no BLAS: :func:`lstsq_gradient_at`); counted.

``apply_policy(policy, method, prepared, f, cond_limit, res)`` changes
``res.grad`` in place at flagged particles and returns ``(n_fixed, used)``;
``res.flag`` keeps the original flags so the singular count stays visible.
"""
from __future__ import annotations

import numpy as np

from sphconv.api.evaluate import evaluate_into
from sphconv.api.prepared import Prepared
from sphconv.methods import METHODS
from sphconv.methods.line.lstsq import lstsq_gradient
from sphconv.plugin.run import get_method

__all__ = ["POLICIES", "FALLBACK", "apply_policy", "check_policy", "lstsq_gradient_at"]

POLICIES = ("nan", "fallback", "lstsq")
FALLBACK = {"kgc": "sph_diff", "cgck": "rk0", "rk1": "rk0", "rk2": "rk1",
            "rk1_solve": "rk0", "rk2_solve": "rk1_solve", "rk3": "rk2"}
FALLBACK.update({f"rk{p}": f"rk{p - 1}" for p in range(4, 7)})


def check_policy(policy: str, method: str) -> str | None:
    """Return None if ``policy`` applies to ``method``, else the reason it does not."""
    if policy not in POLICIES:
        return f"unknown singular policy {policy!r}; allowed: {', '.join(POLICIES)}"
    if policy != "nan" and method not in METHODS:
        return (f"a user's method ({method!r}) has no {policy!r} policy (its chain and "
                f"solves are built for the registry's methods); flagged particles stay NaN")
    if policy == "lstsq" and (not get_method(method).name.startswith("rk")
                              or get_method(method).routine is None):
        return (f"the 'lstsq' policy needs a reproducing kernel rk_p on the line engine, "
                f"not {method!r}")
    return None


def apply_policy(policy, method, prepared: Prepared, f, cond_limit, res):
    """Apply ``policy`` to the flagged particles of ``res`` (``method`` on ``prepared``, field
    ``f`` of shape (n,), already validated); return ``(n_fixed, used)`` (module docstring)."""
    bad = res.flag != 0
    if policy == "nan" or not bad.any():
        return 0, ""
    if policy == "fallback":
        return _fallback(method, prepared, f, cond_limit, res, bad)
    if policy == "lstsq":
        order = METHODS[method].order
        for i in np.flatnonzero(bad):
            res.grad[i] = lstsq_gradient_at(prepared, f, order, cond_limit, int(i))
        return int(np.count_nonzero(bad & np.isfinite(res.grad))), "lstsq"
    raise ValueError(check_policy(policy, method))


def _fallback(method, prepared, f, cond_limit, res, bad):
    """Fill ``bad`` particles from the ``FALLBACK`` chain until finite; ``(n_fixed, used)``."""
    used, name = [], method
    f = np.ascontiguousarray(f, dtype=np.float64)  # no copy for a float64 field
    todo = bad.copy()
    while todo.any() and name in FALLBACK:
        name = FALLBACK[name]
        sub = prepared.new_result()
        evaluate_into(prepared, METHODS[name], f, cond_limit, sub)
        take = todo & (sub.flag == 0)
        res.grad[take] = sub.grad[take]
        todo &= ~take
        used.append(name)
    return int(np.count_nonzero(bad & ~todo)), ",".join(used)


def lstsq_gradient_at(prepared: Prepared, f, p, cond_limit, i):
    """Minimum-norm reproducing-kernel gradient of order ``p`` at particle ``i`` of a line
    engine ``prepared`` (slow, for the few flagged particles).  The kernel weights are
    computed here, element by element; the moments, the pseudo-inverse and the sums are
    jitted loops (:func:`sphconv.methods.line.lstsq.lstsq_gradient`), so no BLAS or
    LAPACK call is on this path and the result is the same on every x86-64 CPU."""
    x, vol, h, kern = prepared.x, prepared.volume, prepared.h, prepared.kernel
    qscale, norm = prepared.qscale, prepared.norm
    j = np.arange(prepared.neighbours.lo[i], prepared.neighbours.hi[i])
    s = (x[i] - x[j]) / h
    q = np.abs(s) * qscale
    w = np.array([kern.w(v) for v in q])
    dw = np.array([kern.dw(v) for v in q])
    a = vol[j] / h * norm * w
    b = vol[j] / h * norm * qscale * dw * np.sign(s)
    fj = np.ascontiguousarray(f[j], dtype=np.float64)
    return lstsq_gradient(s, a, b, fj, int(p), 1.0 / cond_limit) / h
