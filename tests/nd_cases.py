"""Particle sets and checks shared by the d-dimensional method and API tests.

Error budget
------------
``roundoff(res, x, f, h)`` is the per-particle round-off scale of the 1D tests
(tests/test_methods.py), in d dimensions:

    n_i * max(cond_i, 1) * eps * max_{j in N(i)} |f_j| / h

with n_i the neighbour count, cond_i the condition number the method reports (NaN,
i.e. 1, for sph and sph_diff) and the maximum over the brute-force neighbours (and over
the components of a vector field).  A gradient is 1/h times a sum of n_i terms
``f_j * O(1) weight``, so summation leaves about n_i eps max|f_j| / h, and the solve
amplifies it by at most cond_i.  Each test multiplies it by ``FACTOR`` (the measured
ratios are stated where it is used).
"""
from __future__ import annotations

import numpy as np

import sphconv
from sphconv.methods import METHODS
from sphconv.statuses import FLAG_OK

EPS = np.finfo(np.float64).eps
#: Safety factor on ``roundoff``: see the measured ratios in each test file's docstring.
FACTOR = 10.0
#: Every method the cells engine runs, and the moment-system degree of each.
ND_METHODS = [name for name, m in METHODS.items() if m.nd_routine is not None]
#: The methods the brief names (rk4..rk6 run the same routine with larger tables).
CORE = ["sph", "sph_diff", "kgc", "cgck", "rk0", "rk1", "rk2", "rk3", "rk1_solve",
        "rk2_solve", "rk1_ig", "rk2_ig"]
#: Methods with both a line routine and a cells routine (the 1D cross-check).
BOTH = [name for name in ND_METHODS if METHODS[name].routine is not None]


def ref_name(method: str) -> str:
    """The reference's name of a sphconv method (rk1_solve and rk2_solve are rk1, rk2)."""
    return method.replace("_solve", "")


def particles(layout: str, d: int, n: int, seed: int = 1, jitter: float = 0.3):
    """``(x, vol, dx)`` on [0, 1]^d with n intervals per axis: x of shape (N, d), also
    for d = 1 (the 1D layouts, reshaped; uniform volumes dx there too, as in d >= 2)."""
    dx = 1.0 / n
    params = {"jitter": jitter} if layout == "jittered" else {}
    if d == 1:
        x, _ = sphconv.make_particles(layout, 0.0, 1.0, dx, seed=seed, **params)
        x = np.ascontiguousarray(x.reshape(-1, 1))
        return x, np.full(x.shape[0], dx), dx
    x, vol = sphconv.make_particles(layout, 0.0, 1.0, dx, dim=d, seed=seed, **params)
    return x, vol, dx


def smooth_field(x):
    """A non-polynomial field and its exact gradient, x of shape (N, d)."""
    d = x.shape[1]
    w = np.array([1.3, -0.7, 0.9])[:d]
    phase = x @ w + 0.2
    f = np.sin(phase) + np.exp(0.5 * x[:, 0])
    g = np.cos(phase)[:, None] * w[None, :]
    g[:, 0] += 0.5 * np.exp(0.5 * x[:, 0])
    return f, g


def distances(x):
    """Pairwise distances by the cell list's expression: squares summed in axis order
    from 0.0, then sqrt (the same float64 operations, so membership matches bit for bit)."""
    s = np.zeros((x.shape[0], x.shape[0]))
    for k in range(x.shape[1]):
        t = x[:, None, k] - x[None, :, k]
        s = s + t * t
    return np.sqrt(s)


def neighbour_mask(x, radius):
    """Brute-force membership |x_i - x_j| < radius (self included), (N, N) bool."""
    return distances(x) < radius


def roundoff(res, x, f, h, kappa=2.0):
    """The per-particle round-off scale of the module docstring (cubic spline support
    ``kappa h`` unless told)."""
    fa = np.abs(np.asarray(f, dtype=np.float64)).reshape(x.shape[0], -1).max(axis=1)
    mask = neighbour_mask(x, kappa * h)
    fmax = np.where(mask, fa[None, :], 0.0).max(axis=1)
    cond = np.where(np.isnan(res.cond), 1.0, res.cond)
    return res.n_neighbours * np.maximum(cond, 1.0) * EPS * np.maximum(fmax, 1e-300) / h


def check_flag_contract(res, what=""):
    """Every flagged particle has NaN in every gradient component, every unflagged one a
    finite gradient (method contract, rule 6)."""
    g = np.asarray(res.grad).reshape(res.flag.size, -1)
    flagged = res.flag != FLAG_OK
    nan_rows = np.isnan(g).all(axis=1)
    finite_rows = np.isfinite(g).all(axis=1)
    assert np.array_equal(nan_rows, flagged), (
        f"{what}: flagged {np.flatnonzero(flagged)} but NaN rows {np.flatnonzero(nan_rows)}")
    assert finite_rows[~flagged].all(), f"{what}: a non-finite gradient at an unflagged particle"


def assert_within(got, want, bound, where, what):
    """``|got - want| <= bound`` (per particle, max over trailing axes) at ``where``."""
    n = bound.shape[0]
    err = np.abs(np.asarray(got) - np.asarray(want)).reshape(n, -1).max(axis=1)
    bad = where & ~(err <= bound)
    if bad.any():
        ratio = np.where(bad, err / bound, 0.0)
        i = int(np.argmax(ratio))
        raise AssertionError(
            f"{what}: {int(bad.sum())} of {int(where.sum())} particles miss; worst i={i}: "
            f"err={err[i]:.3g}, bound={bound[i]:.3g} (ratio {ratio[i]:.3g})")
    return float(np.max(np.where(where, err / bound, 0.0), initial=0.0))


def rotation(d: int, seed: int) -> np.ndarray:
    """A random proper rotation of R^d (QR of a Gaussian matrix, signs fixed)."""
    if d == 1:
        return np.ones((1, 1))
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.standard_normal((d, d)))
    q = q * np.sign(np.diag(r))[None, :]
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def monomials(d: int, p: int):
    """Exponent tuples of every monomial of total degree <= p in d variables."""
    out = [()]
    for _ in range(d):
        out = [e + (k,) for e in out for k in range(p + 1)]
    return sorted((e for e in out if sum(e) <= p), key=lambda e: (sum(e), e))


def monomial(x, e, centre=0.4):
    """``prod_k (x_k - centre)^e_k`` and its exact gradient, x of shape (N, d)."""
    y = x - centre
    f = np.prod([y[:, k] ** e[k] for k in range(len(e))], axis=0)
    g = np.zeros_like(x)
    for k in range(len(e)):
        if e[k]:
            terms = [y[:, m] ** e[m] if m != k else e[k] * y[:, k] ** (e[k] - 1)
                     for m in range(len(e))]
            g[:, k] = np.prod(terms, axis=0)
    return f, g
