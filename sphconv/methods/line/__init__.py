"""The line engine and its methods: 1D particles on sorted windows.

Contract
--------
Positions are strictly increasing and the neighbours of particle i are the contiguous
window ``lo[i] <= j < hi[i]`` (``sphconv.neighbours.windows``).  Every routine here has
the line signature of rule 1 in ``sphconv.methods.registry``
(``routine(x, vol, f, h, index, qscale, norm, lo, hi, order, cond_limit, grad, cond,
flag)``) and obeys the contract's rules 2-8.  The kernel is evaluated once per
unordered pair, in the pair table of ``sphconv.kernels.pair_table``; each particle's
terms are summed in ascending j, bit-identical to a plain double loop over its window.

Modules
-------
* ``engine``  the sweep: chunks, blocks, the pair table swept by offset, the branch-free
              flags (``first_flag``);
* ``plain``   sph, sph_diff, kgc, cgck;
* ``closed``  rk1, rk2: the paper's closed forms (errata applied, docs/conventions.md);
* ``rkp``     rk0 ... rk6 (and rk1_solve, rk2_solve): the moment system of order p;
* ``lstsq``   the minimum-norm rk_p gradient of one flagged particle, for the ``lstsq``
              singular policy (``sphconv.api.policy``), in plain loops: no BLAS.
"""
