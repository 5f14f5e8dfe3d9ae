"""Gradient methods: the registry, the method contract and the two engines that run them.

Contract
--------
``registry`` holds the low-level table ``METHODS`` of the built-in methods, each a
``Method`` entry, and the method contract as numbered rules (read it first): the
signature of a routine on each engine, scaled offsets, declared exact degree, minimum
neighbours, flags, NaN for flagged particles, cond, determinism, engine and dimensions.
The registry knows nothing of user methods: a name that is not built in is resolved one
level up (``sphconv.plugin.run.get_method``, which is ``sphconv.get_method``).

Two engines, kept on purpose
----------------------------
* ``line``: the 1D line engine, on sorted windows (``lo[i] <= j < hi[i]``).  It runs
  the paper's closed forms (rk1, rk2: ``line.closed``) as the paper writes them, and it
  evaluates the kernel once per unordered pair in a pair table
  (``sphconv.kernels.pair_table``), whose rows it sweeps by offset ``j - i`` in loops
  LLVM vectorises.  It is the fast path in 1D and the reference for every 1D number in
  results/.
* ``cells``: the cells engine, for d = 1, 2, 3, on a cell list.  Its inner loop is
  different: it gathers each particle's neighbours from the stencil of cells, evaluates
  the kernel for them in one batch (``sphconv.kernels.shape_eval``, once per ordered
  pair), and solves the moment systems of a general basis in d dimensions; the rk
  family has no closed form there, and the implicit gradients (rk1_ig, rk2_ig) live
  only here.

The two share the registry, the flags (``line.engine.first_flag``), the small dense
algebra and the monomial tables, but not their loops: merging them would either give up
the 1D pair table and closed forms (slower 1D and different round-off, so every 1D
number in results/ would move) or burden the d-dimensional gather with 1D special
cases.  In 1D both run every method they share (x of shape (N,) on the line engine,
(N, 1) on the cells engine), which cross-checks them (tests/test_methods_nd.py) and is
benchmarked against each other (benchmarks/cells_vs_line.py), so a later decision to
retire either is made with data.

Modules
-------
* ``registry``  the ``Method`` entries, ``METHODS``, ``MAX_ORDER`` and the contract;
* ``line``      the line engine (``line.engine``) and its methods: ``line.plain`` (sph,
                sph_diff, kgc, cgck), ``line.closed`` (rk1, rk2, the paper's closed
                forms), ``line.rkp`` (rk0 ... rk6, rk1_solve, rk2_solve: the moment
                system of order p), ``line.lstsq`` (the minimum-norm rk_p gradient of
                one flagged particle, for the ``lstsq`` singular policy);
* ``cells``     the cells engine (``cells.engine``) and its methods: ``cells.plain``
                (sph, sph_diff, kgc, cgck and the kernel sums), ``cells.rk`` (the rk_p
                family and the implicit gradients);
* ``linalg``    batched small Cholesky factorisation, triangular solves, inverse and
                1-norm on chunk rows (the line engine's rk_p);
* ``small``     small dense factorisations for one particle (the cells engine, and the
                building blocks offered to user methods);
* ``basis``     monomial exponent and moment index tables per (dimension, order).

Exports ``Method``, ``METHODS``, ``FLAG_NAMES`` and ``MAX_ORDER``.
"""
from __future__ import annotations

from sphconv.statuses import FLAG_NAMES
from sphconv.methods.registry import MAX_ORDER, METHODS, Method

__all__ = ["Method", "METHODS", "FLAG_NAMES", "MAX_ORDER"]
