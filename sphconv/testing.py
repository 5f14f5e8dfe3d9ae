"""Check that a gradient method honours the method contract: ``check_method``.

    >>> from sphconv.testing import check_method
    >>> report = check_method("kgc", dims=(1,))
    >>> report.ok
    True

``sphconv verify-method NAME`` prints the same report.  For every dimension the method
claims (or those asked for), ``check_method`` checks:

1. **reproduction**: the gradient of a polynomial of the declared degree (every monomial
   up to it, fixed pseudo-random coefficients, centred off the lattice) is exact at every
   unflagged particle, on a lattice (``nodes``) and on jittered particles, both
   boundaries included, within the round-off bound
   ``tol_i = ROUNDOFF * n_i * max(1, cond_i) * eps * (max|f| / h + max|grad f|)``
   (the contract's ``n_i cond_i eps``, with room for the sums' growth: a method off by
   one degree errs by O(h^k) times the field's scale, ten or more orders above it);
   and no more than half the particles of these healthy layouts are flagged;
2. **shapes**: ``grad`` (n,) for x of shape (n,) and (n, d) otherwise, (n, m, d) for m
   fields; float64 ``grad`` and ``cond``, int8 ``flag``; m fields at once give each
   field's own result (to round-off);
3. **starved supports**: with a support radius below the spacing (only the particle
   itself is a neighbour), a method that needs more than one neighbour flags every
   particle ``too_few_neighbours`` with a NaN gradient, and one that needs a single one
   returns finite values;
4. **determinism**: one thread and all threads give the same bits (rule 8);
5. **raw outputs** (a user's method): flagged particles are NaN as the method wrote them
   (sphconv masks them anyway), flags are 0-3.

Each check is a ``Finding`` with what failed and where: the particle, its position,
its error against its tolerance, its condition number and neighbour count.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

__all__ = ["check_method", "Finding", "Report", "ROUNDOFF"]

#: The factor on ``n_i * cond_i * eps`` in the reproduction bound (module docstring).
ROUNDOFF = 1000.0
#: Spacing per dimension on [0, 1]^d: 21, 121 and 216 particles.
_DX = {1: 0.05, 2: 0.1, 3: 0.2}
#: Spacing of the determinism check: 2001, 1681 and 1331 particles, several chunks of
#: the parallel loop (``CELL_CHUNK``, ``threads.CHUNK``: 256 particles).
_DX_MANY = {1: 0.0005, 2: 0.025, 3: 0.1}
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class Finding:
    """One check: its name, where it ran, whether it held, and what was seen."""

    check: str
    where: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f"{'PASS' if self.ok else 'FAIL'}  {self.check:<13} {self.where:<28} {self.detail}"


@dataclass
class Report:
    """Every ``Finding`` of ``check_method`` for ``method``; ``ok`` when all held."""

    method: str
    findings: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(f.ok for f in self.findings)

    @property
    def failures(self) -> list:
        return [f for f in self.findings if not f.ok]

    def text(self) -> str:
        head = f"verify-method {self.method}: " + (
            "every check passed" if self.ok else f"{len(self.failures)} of "
            f"{len(self.findings)} checks failed")
        return "\n".join([head, *(f.line() for f in self.findings)]) + "\n"

    def as_dict(self) -> dict:
        return {"method": self.method, "ok": self.ok,
                "findings": [dict(vars(f)) for f in self.findings]}


def _poly(d: int, degree: int, seed: int):
    """``(f, grad)`` callables of a polynomial with every monomial of degree <= ``degree``
    in ``x - c`` (c = 0.37, 0.41, 0.29 per axis), coefficients uniform in [-1, 1]."""
    rng = np.random.default_rng(seed)
    c = np.array([0.37, 0.41, 0.29][:d])
    exps = [e for e in itertools.product(range(degree + 1), repeat=d) if sum(e) <= degree]
    coef = rng.uniform(-1.0, 1.0, len(exps))

    def f(x):
        r = x - c
        return sum(a * np.prod(r ** np.array(e), axis=1) for a, e in zip(coef, exps))

    def grad(x):
        r = x - c
        g = np.zeros_like(x)
        for a, e in zip(coef, exps):
            for k in range(d):
                if e[k]:
                    ek = np.array(e)
                    ek[k] -= 1
                    g[:, k] += a * e[k] * np.prod(r ** ek, axis=1)
        return g

    return f, grad


def _where(x, i) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in np.atleast_1d(x[i])) + ")"


def _particles(layout, d, dx=None):
    """``(x, x_in, vol)``: positions as (n, d), as the API takes them ((n,) in 1D: the line
    engine, the studies' path), and volumes."""
    from .particles import make_particles

    x, vol = make_particles(layout, 0.0, 1.0, dx or _DX[d], dim=d, seed=1)
    return (x.reshape(-1, 1) if d == 1 else x), x, vol


def _eta_for(meth, d) -> float:
    """A smoothing ratio whose supports hold enough neighbours for the method's basis."""
    return 1.5 + 0.5 * max(meth.order - 1, 0) + (0.5 if meth.need == "basis" and d == 3 else 0)


def _reproduction(name, meth, d, layout, seed):
    from .api import gradient

    x, xin, vol = _particles(layout, d)
    h = _eta_for(meth, d) * _DX[d]
    where = f"dim {d}, {layout} (eta {h / _DX[d]:g})"
    if meth.degree < 0:
        return [Finding("reproduction", where, True, "not checked: declared degree -1")]
    fn, gn = _poly(d, meth.degree, seed)
    f, exact = fn(x), gn(x)
    res = gradient(name, xin, vol, f, h)
    g = res.grad.reshape(exact.shape)
    scale = float(np.max(np.abs(f))) / h + float(np.max(np.abs(exact))) + 1e-300
    cond = np.where(np.isfinite(res.cond), np.maximum(res.cond, 1.0), 1.0)
    tol = ROUNDOFF * res.n_neighbours * cond * _EPS * scale
    ok = res.flag == 0
    err = np.linalg.norm(g - exact, axis=1)
    bad = ok & ~(err <= tol)
    out = []
    if bad.any():
        i = int(np.argmax(np.where(bad, err / tol, -1.0)))
        out.append(Finding("reproduction", where, False,
                           f"degree {meth.degree} not reproduced at {int(bad.sum())} of "
                           f"{len(x)} particles; worst: particle {i} at {_where(x, i)}: "
                           f"|error| {err[i]:.3g} > tol {tol[i]:.3g} (cond {res.cond[i]:.3g}, "
                           f"{int(res.n_neighbours[i])} neighbours)"))
    else:
        worst = float(np.max(np.where(ok, err / tol, 0.0)))
        out.append(Finding("reproduction", where, True,
                           f"degree {meth.degree} exact at {int(ok.sum())} of {len(x)} "
                           f"unflagged particles (max error/tol {worst:.2g})"))
    n_flag = int((~ok).sum())
    out.append(Finding("healthy flags", where, n_flag <= len(x) // 2,
                       f"{n_flag} of {len(x)} particles flagged"))
    return out


def _shapes(name, d):
    from .api import gradient

    x, xin, vol = _particles("nodes", d)
    h = 1.5 * _DX[d]
    f1 = np.sin(2.0 * x[:, 0]) + 0.5
    f2 = np.cos(3.0 * x[:, -1])
    a = gradient(name, xin, vol, f1, h)
    b = gradient(name, xin, vol, f2, h)
    both = gradient(name, xin, vol, np.stack([f1, f2], axis=1), h)
    n = len(x)
    want = (n,) if d == 1 else (n, d)
    want2 = (n, 2) if d == 1 else (n, 2, d)
    problems = []
    if a.grad.shape != want or both.grad.shape != want2:
        problems.append(f"grad shapes {a.grad.shape} and {both.grad.shape}, expected {want} "
                        f"and {want2}")
    if a.grad.dtype != np.float64 or a.cond.dtype != np.float64 or a.flag.dtype != np.int8:
        problems.append(f"dtypes grad {a.grad.dtype}, cond {a.cond.dtype}, flag "
                        f"{a.flag.dtype}; expected float64, float64, int8")
    if not problems:
        for k, one in enumerate((a, b)):
            col = both.grad[:, k]
            s = float(np.nanmax(np.abs(one.grad))) + 1e-300
            if not np.allclose(col, one.grad, rtol=1e-12, atol=1e-12 * s, equal_nan=True):
                problems.append(f"field {k} of two differs from the field alone by "
                                f"{float(np.nanmax(np.abs(col - one.grad))):.3g}")
    where = f"dim {d}, nodes (eta 1.5)"
    return [Finding("shapes", where, not problems, "; ".join(problems) or
                    f"grad {want} and {want2} for 2 fields, float64/float64/int8, fields "
                    "independent")]


def _starved(name, meth, d):
    from .api import gradient
    from .statuses import FLAG_FEW

    x, xin, vol = _particles("nodes", d)
    f = np.sin(2.0 * x[:, 0])
    res = gradient(name, xin, vol, f, 0.4 * _DX[d])  # kappa h = 0.8 dx: self only
    g = res.grad.reshape(len(x), -1)
    where = f"dim {d}, nodes (eta 0.4)"
    need = meth.min_neighbours_for(d)
    if need > 1:
        wrong = (res.flag != FLAG_FEW) | ~np.isnan(g).all(axis=1)
        detail = (f"every particle flagged too_few_neighbours with NaN (needs {need})"
                  if not wrong.any() else
                  f"{int(wrong.sum())} of {len(x)} particles with 1 neighbour (needs {need}) "
                  f"not flagged too_few_neighbours with NaN; first: particle "
                  f"{int(np.argmax(wrong))} flag {int(res.flag[np.argmax(wrong)])}")
        return [Finding("starved", where, not wrong.any(), detail)]
    wrong = ~np.isfinite(g).all(axis=1)
    return [Finding("starved", where, not wrong.any(),
                    f"{int(wrong.sum())} non-finite of {len(x)} (a method needing one "
                    "neighbour must return values)")]


def _determinism(name, d):
    import numba

    from .api import bind, evaluate_into, prepare
    from .threads import limit_threads

    if numba.get_num_threads() < 2:
        return [Finding("determinism", f"dim {d}", True, "not checked: one thread available")]
    x, xin, vol = _particles("jittered", d, _DX_MANY[d])
    prep = prepare(xin, vol, 1.5 * _DX_MANY[d])
    f = np.sin(2.0 * x[:, 0]) * np.cos(x[:, -1])
    runs = []
    for threads in (1, numba.get_num_threads()):
        call, res = bind(name, prep, f)
        with limit_threads(threads):
            evaluate_into(call.prepared, call.method, call.f, call.cond_limit, res)
        runs.append((res.grad.copy(), res.cond.copy(), res.flag.copy()))
    same = all(np.array_equal(p, q, equal_nan=True) for p, q in zip(*runs))
    return [Finding("determinism", f"dim {d}, jittered (eta 1.5)", same,
                    f"1 and {numba.get_num_threads()} threads give "
                    f"{'the same bits' if same else 'different results'}")]


def _raw(meth, d):
    """A user's method called directly: flags in range, NaN where it flags."""
    from .api import prepare
    from .plugin import Context, read_only

    x, xin, vol = _particles("jittered", d)
    prep = prepare(x, vol, 1.2 * _DX[d])  # x of shape (n, d): the cells engine's particles
    n = prep.n
    fs = np.ascontiguousarray(np.sin(2.0 * prep.x[:, :1]))
    g, c, fl = np.full((n, 1, d), np.nan), np.full(n, np.nan), np.zeros(n, dtype=np.int8)
    meth.nd_routine.user(Context(prep, read_only(fs), 1e12, g, c, fl))
    where = f"dim {d}, jittered (eta 1.2)"
    if ((fl < 0) | (fl > 3)).any():
        return [Finding("raw outputs", where, False, f"flag values {sorted(set(fl.tolist()))}"
                        "; allowed 0-3")]
    leak = (fl != 0) & np.isfinite(g).any(axis=(1, 2))
    return [Finding("raw outputs", where, not leak.any(),
                    f"{int(leak.sum())} flagged particles with finite values (rule 6: NaN)"
                    if leak.any() else f"{int((fl != 0).sum())} flagged, all NaN")]


def check_method(name: str, dims: tuple | None = None, seed: int = 0) -> Report:
    """Check ``name`` (a built-in method, a spec or a plugin name) against the contract
    in each of its dimensions (or ``dims``); a ``Report`` (module docstring).  ValueError
    for an unknown method or a dimension it does not claim."""
    from .methods import get_method

    meth = get_method(name)
    dims = meth.dims if dims is None else tuple(dims)
    for d in dims:
        if d not in meth.dims:
            raise ValueError(f"method {name!r} claims dims {meth.dims}; not {d}")
    report = Report(name)
    for d in dims:
        for layout in ("nodes", "jittered"):
            report.findings += _reproduction(name, meth, d, layout, seed)
        report.findings += _shapes(name, d)
        report.findings += _starved(name, meth, d)
        report.findings += _determinism(name, d)
        if meth.engine == "plugin":
            report.findings += _raw(meth, d)
    return report
