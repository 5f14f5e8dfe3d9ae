"""The ``lstsq`` singular policy: jitted loops, no BLAS, against the NumPy formula.

``sphconv.api.policy.lstsq_gradient_at`` builds the kernel weights of one flagged
particle and hands them to ``sphconv.methods.line.lstsq.lstsq_gradient`` (moments,
a cyclic-Jacobi pseudo-inverse, the sums: plain loops).  Its slow, obviously correct
twin is the NumPy formula it replaced (``numpy.linalg.pinv`` and matrix products),
kept here.  The two agree to round-off amplified by the kept part of the moment
matrix' condition number; they are not bit-identical (BLAS sums in other orders),
which is the point: the jitted one gives the same bits on every CPU.
"""
import numpy as np
import pytest

import sphconv
from sphconv.api.policy import apply_policy, lstsq_gradient_at
from sphconv.methods import METHODS
from sphconv.methods.line.lstsq import symmetric_pinv

EPS = np.finfo(float).eps


def numpy_lstsq_gradient(prepared, f, p, cond_limit, i):
    """The minimum-norm rk_p gradient at particle i with NumPy's pinv (the twin)."""
    x, vol, h, kern = prepared.x, prepared.volume, prepared.h, prepared.kernel
    qscale, norm = prepared.qscale, prepared.norm
    j = np.arange(prepared.neighbours.lo[i], prepared.neighbours.hi[i])
    s = (x[i] - x[j]) / h
    q = np.abs(s) * qscale
    w = np.array([kern.w(v) for v in q])
    dw = np.array([kern.dw(v) for v in q])
    a = vol[j] / h * norm * w
    b = vol[j] / h * norm * qscale * dw * np.sign(s)
    n = p + 1
    powers = s[None, :] ** np.arange(2 * n - 1)[:, None]
    mom, dmom = powers @ a, powers @ b
    k = np.add.outer(np.arange(n), np.arange(n))
    mat = mom[k]
    tmat = dmom[k] + np.where(k > 0, k * mom[np.maximum(k - 1, 0)], 0.0)
    pinv = np.linalg.pinv(mat, rcond=1.0 / cond_limit)
    c = pinv[:, 0]
    dc = -pinv @ (tmat @ c)
    fm, gm = powers[:n] @ (f[j] * a), powers[:n] @ (f[j] * b)
    ks = np.arange(n)
    sv = np.linalg.svd(mat, compute_uv=False)
    kept = sv[sv > sv[0] / cond_limit]
    return (c @ gm + dc @ fm + (c[1:] * ks[1:]) @ fm[:-1]) / h, kept[0] / kept[-1]


@pytest.mark.parametrize("method", ["rk2", "rk3"])
@pytest.mark.parametrize("layout", ["nodes", "jittered"])
def test_lstsq_matches_numpy_at_every_flagged_particle(method, layout):
    """The stress scene policy_lstsq (eta = 1, where the ends are singular), on nodes
    and jittered particles: every flagged particle gets the NumPy value to within
    100 eps x (the condition number of the kept part of its moment matrix: largest over
    smallest singular value kept) relative to the field's gradient scale: pinv's
    forward error is about that cond x eps, and 100 covers the sums over the few
    neighbours and the derivative terms."""
    dx = 0.05
    x, vol = sphconv.make_particles(layout, 0.0, 2.0, dx, seed=2)
    f = np.sin(2 * x) + x ** 3
    prep = sphconv.prepare(x, vol, h=1.0 * dx)
    res = sphconv.run_prepared(method, prep, f)
    bad = np.flatnonzero(res.flag != 0)
    assert bad.size >= 1, "the scene must have singular particles to test"
    p, limit = METHODS[method].order, 1e12
    scale = np.max(np.abs(2 * np.cos(2 * x) + 3 * x ** 2))
    for i in bad:
        mine = lstsq_gradient_at(prep, f, p, limit, int(i))
        ref, cond = numpy_lstsq_gradient(prep, f, p, limit, int(i))
        assert np.isfinite(mine) and np.isfinite(ref)
        tol = 100 * EPS * cond * scale
        assert abs(mine - ref) <= tol, (i, mine, ref, tol)


def test_apply_policy_uses_it_and_keeps_the_flags():
    dx = 0.05
    x, vol = sphconv.make_particles("nodes", 0.0, 2.0, dx)
    f = x ** 2
    prep = sphconv.prepare(x, vol, h=dx)
    res = sphconv.run_prepared("rk2", prep, f)
    flags = res.flag.copy()
    n_fixed, used = apply_policy("lstsq", "rk2", prep, f, 1e12, res)
    assert used == "lstsq" and n_fixed == np.count_nonzero(flags) > 0
    assert np.array_equal(res.flag, flags) and np.all(np.isfinite(res.grad))
    for i in np.flatnonzero(flags):
        assert res.grad[i] == lstsq_gradient_at(prep, f, 2, 1e12, int(i))


def test_symmetric_pinv_against_numpy():
    """Random symmetric matrices up to 7 x 7 (the moment systems of rk0..rk6), full rank,
    rank deficient and with one tiny eigenvalue below the cut: the pseudo-inverse agrees
    with numpy.linalg.pinv to 100 eps x cond of the kept part (its forward error)."""
    rng = np.random.default_rng(0)
    for n in range(1, 8):
        for trial in range(30):
            q, _ = np.linalg.qr(rng.normal(size=(n, n)))
            lam = rng.uniform(0.1, 10.0, n) * rng.choice([-1.0, 1.0], n)
            if trial % 3 == 0:
                lam[: n // 2] = 0.0
            elif trial % 3 == 1:
                lam[0] = 1e-14
            a = q @ np.diag(lam) @ q.T
            a = (a + a.T) / 2
            mine, ref = symmetric_pinv(a, 1e-12), np.linalg.pinv(a, rcond=1e-12)
            kept = np.abs(lam[np.abs(lam) > 1e-12 * np.abs(lam).max()])
            cond = kept.max() / kept.min()
            assert np.abs(mine - ref).max() <= 100 * EPS * cond * np.abs(ref).max(), (n, trial)


def test_the_comparison_can_fail():
    """Negative control: the twin sees a wrong value (the NumPy value shifted by one part
    in 1e6 of the gradient scale) as outside the tolerance at an ill-conditioned end."""
    dx = 0.05
    x, vol = sphconv.make_particles("nodes", 0.0, 2.0, dx)
    f = x ** 3
    prep = sphconv.prepare(x, vol, h=dx)
    i = int(np.flatnonzero(sphconv.run_prepared("rk2", prep, f).flag)[0])
    ref, cond = numpy_lstsq_gradient(prep, f, 2, 1e12, i)
    tol = 100 * EPS * cond * 12.0
    assert abs((ref + 1e-6 * 12.0) - ref) > tol
