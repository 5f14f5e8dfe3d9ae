"""The cells engine and its methods: particles in d = 1, 2, 3 dimensions on a cell list.

Contract
--------
Particles arrive in cell order (``sphconv.neighbours.cells.CellList``); each routine
has the cells signature of rule 1 in ``sphconv.methods.registry``
(``routine(x, vol, f, h, index, qscale, norm, radius, start, shape, order, tabs,
cond_limit, perm, grad, cond, flag)``, f of shape (N, m), grad (N, m, d)), obeys rules
2-8, and writes particle i's results at ``perm[i]``, the caller's order.  For each
particle, ``engine.gather`` collects its neighbours from the stencil of cells in a fixed
order and evaluates the kernel for all of them in one batch
(``sphconv.kernels.shape_eval``); a method then sums over them in that order.

Modules
-------
* ``engine``  chunks of cells, the gather, the sweep, ``take_rows`` (a field in cell
              order);
* ``plain``   sph, sph_diff, kgc, cgck, and the kernel sums ``sum_j W_ij``;
* ``rk``      the rk_p family from its moment system in d dimensions, and the implicit
              gradients rk1_ig, rk2_ig; the monomial tables ``rk_tables``.
"""
