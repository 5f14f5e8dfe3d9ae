"""Check that a gradient method honours the method contract: ``check_method``.

    >>> from sphconv.testing import check_method
    >>> report = check_method("kgc", dims=(1,))
    >>> report.ok
    True

``sphconv verify-method NAME`` prints the same report.  For every dimension the method
claims (or those asked for), ``check_method`` checks:

1. **reproduction**: the gradient of a polynomial of the declared degree (every monomial
   up to it, fixed pseudo-random coefficients, centred off the lattice) is exact at every
   particle, on a lattice (``nodes``) and on jittered particles, both boundaries
   included, within the round-off bound
   ``tol_i = ROUNDOFF * n_i * min(max(1, cond_i), COND_CAP) * eps * (max|f| / h + max|grad f|)``
   (the contract's ``n_i cond_i eps``; the built-in methods stay below 4% of it, while a
   method off by one degree errs by O(h^k) times the field's scale, ten or more orders
   above it; ``COND_CAP`` keeps a method from widening its own tolerance by reporting a
   huge ``cond``);
2. **healthy flags**: no particle of these layouts is flagged (their supports hold the
   neighbours the method needs: :func:`_eta_for`, :func:`_spacing`);
3. **flag rules**, on every evaluation: ``too_few_neighbours`` exactly where a particle has
   fewer neighbours than the method's minimum, ``ill_conditioned`` only where ``cond >
   cond_limit``, no unflagged particle above it, and no ``overflow`` (a non-finite value
   the method returned without flagging it, which sphconv flags);
4. **shapes**: ``grad`` (n,) for x of shape (n,) and (n, d) otherwise, (n, m, d) for m
   fields; float64 ``grad`` and ``cond``, int8 ``flag``; m fields at once give each
   field's own result (to round-off);
5. **starved supports**: support radii of 0.8, 1.2 and 1.5 spacings (self only, then a
   few neighbours): flag rule 3 at every particle (so a method that needs one neighbour
   returns finite values), NaN where flagged;
6. **determinism**: one thread and all threads give the same bits (rule 8), on about
   2,000 particles (several parallel chunks);
7. **raw outputs** (a user's method): flagged particles are NaN as the method wrote them
   (sphconv masks them anyway), flags are 0-3.

A check whose method raised is a failure naming the exception and the line that raised
it.  Each finding says where it ran; a failure names the first particle at fault, its
position and what was seen there.
"""
from __future__ import annotations

import itertools
import traceback
from dataclasses import dataclass, field

import numpy as np

__all__ = ["check_method", "Finding", "Report", "ROUNDOFF", "COND_CAP"]

#: The factor on ``n_i * cond_i * eps`` in the reproduction bound (module docstring).
ROUNDOFF = 10.0
#: The largest ``cond_i`` the bound takes from the method (module docstring).
COND_CAP = 1e6
#: Spacing per dimension on [0, 1]^d: 21, 121 and 216 particles.
_DX = {1: 0.05, 2: 0.1, 3: 0.2}
#: Spacing of the determinism check: 2001, 1681 and 1331 particles, several chunks of
#: the parallel loop (``CELL_CHUNK``, ``threads.CHUNK``: 256 particles).
_DX_MANY = {1: 0.0005, 2: 0.025, 3: 0.1}
_EPS = float(np.finfo(float).eps)
_STARVED_ETA = (0.4, 0.6, 0.75)


@dataclass(frozen=True)
class Finding:
    """One check: its name, where it ran, whether it held, and what was seen.
    ``skipped``: not run here (it holds, vacuously)."""

    check: str
    where: str
    ok: bool
    detail: str
    skipped: bool = False

    def line(self) -> str:
        tag = "SKIP" if self.skipped else ("PASS" if self.ok else "FAIL")
        return f"{tag}  {self.check:<13} {self.where:<28} {self.detail}"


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


def _spacing(meth, d, many=False) -> float:
    """The spacing on [0, 1]^d: ``_DX`` (``_DX_MANY``), finer in 3D for a basis of order
    p so that each axis holds at least p + 3 nodes (a degree-p polynomial of one
    coordinate needs p + 1 distinct values in every support)."""
    dx = (_DX_MANY if many else _DX)[d]
    if meth.need == "basis" and round(1.0 / dx) < meth.order + 3:
        dx = 1.0 / (meth.order + 3)
    return dx


def _particles(layout, d, dx):
    """``(x, x_in, vol)``: positions as (n, d), as the API takes them ((n,) in 1D: the line
    engine, the studies' path), and volumes."""
    from sphconv.particles import make_particles

    x, vol = make_particles(layout, 0.0, 1.0, dx, dim=d, seed=1)
    return (x.reshape(-1, 1) if d == 1 else x), x, vol


def _eta_for(meth, d) -> float:
    """A smoothing ratio whose supports hold enough neighbours for the method's basis."""
    return 1.5 + 0.5 * max(meth.order - 1, 0) + (0.5 if meth.need == "basis" and d == 3 else 0)


def _flag_problems(res, need, cond_limit) -> list:
    """Rule 3 of the module docstring at every particle of ``res``: the first violation
    of each kind, as text."""
    from sphconv.statuses import FLAG_FEW, FLAG_ILLCOND, FLAG_OK, FLAG_OVERFLOW

    n, fl, cond = res.n_neighbours, res.flag, res.cond
    out = []
    rules = (((fl == FLAG_FEW) != (n < need),
              f"too_few_neighbours must be exactly where n < {need}"),
             ((fl == FLAG_ILLCOND) & ~(cond > cond_limit),
              "ill_conditioned with cond <= cond_limit"),
             ((fl == FLAG_OK) & (cond > cond_limit), "unflagged with cond > cond_limit"),
             # sphconv flags what a method returned non-finite without a flag of its own
             (fl == FLAG_OVERFLOW, "non-finite values the method did not flag (overflow)"))
    for bad, what in rules:
        if bad.any():
            i = int(np.argmax(bad))
            out.append(f"{what}: particle {i} has {int(n[i])} neighbours, flag {int(fl[i])}, "
                       f"cond {cond[i]:.3g} ({int(bad.sum())} such)")
    return out


def _reproduction(name, meth, d, layout, seed):
    from sphconv.api import DEFAULT_COND_LIMIT, gradient

    dx = _spacing(meth, d)
    x, xin, vol = _particles(layout, d, dx)
    eta = _eta_for(meth, d)
    h = eta * dx
    where = f"dim {d}, {layout} (eta {eta:g}, N {len(x)})"
    if meth.degree < 0:
        fn, gn = _poly(d, 1, seed)  # only the flags and values are checked
    else:
        fn, gn = _poly(d, meth.degree, seed)
    f, exact = fn(x), gn(x)
    res = gradient(name, xin, vol, f, h)
    g = res.grad.reshape(exact.shape)
    scale = float(np.max(np.abs(f))) / h + float(np.max(np.abs(exact))) + 1e-300
    cond = np.where(np.isfinite(res.cond), np.clip(res.cond, 1.0, COND_CAP), 1.0)
    tol = ROUNDOFF * res.n_neighbours * cond * _EPS * scale
    ok = res.flag == 0
    err = np.linalg.norm(g - exact, axis=1)
    out = []
    if meth.degree < 0:
        out.append(Finding("reproduction", where, True, "declared degree -1: nothing to "
                           "reproduce", skipped=True))
    elif (bad := ok & ~(err <= tol)).any():
        i = int(np.argmax(np.where(bad, err / tol, -1.0)))
        out.append(Finding("reproduction", where, False,
                           f"degree {meth.degree} not reproduced at {int(bad.sum())} of "
                           f"{len(x)} particles; worst: particle {i} at {_where(x, i)}: "
                           f"|error| {err[i]:.3g} > tol {tol[i]:.3g} (cond {res.cond[i]:.3g}, "
                           f"{int(res.n_neighbours[i])} neighbours)"))
    else:
        worst = float(np.max(np.where(ok, err / tol, 0.0)))
        finite = res.cond[np.isfinite(res.cond)]
        max_cond = float(finite.max()) if finite.size else float("nan")
        out.append(Finding("reproduction", where, True,
                           f"degree {meth.degree} exact at {int(ok.sum())} of {len(x)} "
                           f"particles (max error/tol {worst:.2g}, max cond {max_cond:.3g})"))
    n_flag = int((~ok).sum())
    first = f"; first: particle {int(np.argmax(~ok))} flag {int(res.flag[np.argmax(~ok)])}"
    out.append(Finding("healthy flags", where, n_flag == 0,
                       f"{n_flag} of {len(x)} particles flagged" + (first if n_flag else "")))
    probs = _flag_problems(res, meth.min_neighbours_for(d), DEFAULT_COND_LIMIT)
    out.append(Finding("flag rules", where, not probs, "; ".join(probs) or
                       "flags consistent with neighbours and cond"))
    return out


def _shapes(name, meth, d):
    from sphconv.api import gradient

    dx = _spacing(meth, d)
    x, xin, vol = _particles("nodes", d, dx)
    h = _eta_for(meth, d) * dx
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
    if not problems and not (a.flag == 0).any():
        problems.append("every particle flagged: nothing to compare")
    if not problems:
        for k, (one, fk) in enumerate(((a, f1), (b, f2))):
            # two fields may run on another engine (1D: the cells engine), so the sums
            # differ by round-off: the reproduction bound with this field's scale
            col = both.grad[:, k].reshape(n, -1)
            mine = one.grad.reshape(n, -1)
            cond = np.where(np.isfinite(one.cond), np.clip(one.cond, 1.0, COND_CAP), 1.0)
            scale = float(np.max(np.abs(fk))) / h + float(np.nanmax(np.abs(mine)))
            tol = ROUNDOFF * one.n_neighbours * cond * _EPS * scale
            gap = np.abs(col - mine).max(axis=1)
            bad = ~((gap <= tol) | (np.isnan(col).all(axis=1) & np.isnan(mine).all(axis=1)))
            if bad.any():
                i = int(np.argmax(bad))
                problems.append(f"field {k} of two differs from the field alone at "
                                f"{int(bad.sum())} particles; first: particle {i} at "
                                f"{_where(x, i)} by {gap[i]:.3g} > tol {tol[i]:.3g}")
    return [Finding("shapes", f"dim {d}, nodes (N {n})", not problems, "; ".join(problems) or
                    f"grad {want} and {want2} for 2 fields, float64/float64/int8, fields "
                    "independent")]


def _starved(name, meth, d):
    from sphconv.api import DEFAULT_COND_LIMIT, gradient
    from sphconv.statuses import FLAG_NAMES

    dx = _spacing(meth, d)
    x, xin, vol = _particles("nodes", d, dx)
    f = np.sin(2.0 * x[:, 0])
    need = meth.min_neighbours_for(d)
    out = []
    for eta in _STARVED_ETA:  # kappa h = 0.8, 1.2, 1.5 dx with the cubic spline
        res = gradient(name, xin, vol, f, eta * dx)
        g = res.grad.reshape(len(x), -1)
        probs = _flag_problems(res, need, DEFAULT_COND_LIMIT)
        flagged = res.flag != 0
        if (flagged & ~np.isnan(g).all(axis=1)).any():
            probs.append("a flagged particle has a value")
        if need == 1 and not np.isfinite(g[~flagged]).all():
            probs.append("non-finite values where unflagged")
        counts = np.bincount(res.flag.astype(np.int64), minlength=5)
        seen = ", ".join(f"{FLAG_NAMES[k]} {int(c)}" for k, c in enumerate(counts) if c)
        out.append(Finding("starved", f"dim {d}, nodes (eta {eta:g})", not probs,
                           "; ".join(probs) or
                           f"{int((res.n_neighbours < need).sum())} of {len(x)} particles "
                           f"below {need} neighbours; flags: {seen}"))
    return out


def _determinism(name, meth, d):
    import numba

    from sphconv.api import bind, evaluate_into, prepare
    from sphconv.threads import limit_threads

    if numba.get_num_threads() < 2:
        return [Finding("determinism", f"dim {d}", True, "one thread available",
                        skipped=True)]
    dx = _spacing(meth, d, many=True)
    x, xin, vol = _particles("jittered", d, dx)
    prep = prepare(xin, vol, _eta_for(meth, d) * dx)
    f = np.sin(2.0 * x[:, 0]) * np.cos(x[:, -1])
    runs = []
    for threads in (1, numba.get_num_threads()):
        call, res = bind(name, prep, f)
        with limit_threads(threads):
            evaluate_into(call.prepared, call.method, call.f, call.cond_limit, res)
        runs.append((res.grad.copy().reshape(len(x), -1), res.cond.copy(), res.flag.copy()))
    where = f"dim {d}, jittered (N {len(x)})"
    for what, p, q in zip(("grad", "cond", "flag"), *runs):
        differ = ~((p == q) | (np.isnan(p) & np.isnan(q)))
        if differ.ndim > 1:
            differ = differ.any(axis=1)
        if differ.any():
            i = int(np.argmax(differ))
            return [Finding("determinism", where, False,
                            f"1 and {numba.get_num_threads()} threads differ in {what} at "
                            f"{int(differ.sum())} particles; first: particle {i} at "
                            f"{_where(x, i)}")]
    return [Finding("determinism", where, True,
                    f"1 and {numba.get_num_threads()} threads give the same bits")]


def _raw(meth, d):
    """A user's method called directly: flags in range, NaN where it flags."""
    from sphconv.api import prepare
    from sphconv.plugin.contract import Context, read_only

    dx = _spacing(meth, d)
    x, xin, vol = _particles("jittered", d, dx)
    prep = prepare(x, vol, 1.2 * dx)  # x of shape (n, d): the cells engine's particles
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


def _guarded(check: str, d: int, run) -> list:
    """``run()``'s findings, or one failure naming the exception and where it was raised."""
    try:
        return run()
    except Exception as e:  # the method under test raised: a finding, not a crash
        frame = traceback.extract_tb(e.__traceback__)[-1]
        return [Finding(check, f"dim {d}", False, f"raised {type(e).__name__}: {e} "
                        f"({frame.filename}:{frame.lineno})")]


def check_method(name: str, dims: tuple | None = None, seed: int = 0) -> Report:
    """Check ``name`` (a built-in method, a spec or a plugin name) against the contract
    in each of its dimensions (or ``dims``); a ``Report`` (module docstring).  ValueError
    for an unknown method or a dimension it does not claim."""
    from sphconv.plugin.run import get_method

    meth = get_method(name)
    dims = meth.dims if dims is None else tuple(dims)
    for d in dims:
        if d not in meth.dims:
            raise ValueError(f"method {name!r} claims dims {meth.dims}; not {d}")
    report = Report(name)
    for d in dims:
        checks = [("reproduction", lambda lay=lay: _reproduction(name, meth, d, lay, seed))
                  for lay in ("nodes", "jittered")]
        checks += [("shapes", lambda: _shapes(name, meth, d)),
                   ("starved", lambda: _starved(name, meth, d)),
                   ("determinism", lambda: _determinism(name, meth, d))]
        if meth.engine == "plugin":
            checks.append(("raw outputs", lambda: _raw(meth, d)))
        for check, run in checks:
            report.findings += _guarded(check, d, run)
    return report
