"""The ``sphconv`` command (click), a thin layer over the packages below it.

:mod:`~sphconv.cli.main` defines the group ``main`` (the console script
``sphconv = sphconv.cli.main:main``) and the commands run, list, info, plot, check and
matrix; it adds the commands defined in :mod:`~sphconv.cli.init` (init),
:mod:`~sphconv.cli.results` (compare, merge) and :mod:`~sphconv.cli.methods`
(verify-method).  What they share (exit codes, strict JSON output, a finite float
option type) is in :mod:`~sphconv.cli.common`, which imports no other command module,
so no command module imports ``main``.

The package exports nothing itself.  No number is computed here, and no module of it
is part of the cache key (``sphconv.run.study.code_version``).
"""
