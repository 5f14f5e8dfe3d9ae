"""Running a study: its cases, their evaluation into rows, and a run into a results folder.

* :mod:`~sphconv.run.study`: a Study's scenes into cases (``expand``), the evaluation
  of a group of cases sharing particles into rows (``compute_group``), and the cache
  key's code version (``code_version``, which hashes only the sources that compute a
  row: ``COMPUTING_SOURCES``);
* :mod:`~sphconv.run.norms`: the error norms and round-off floor of a row;
* :mod:`~sphconv.run.runner`: ``run_study``, a whole run (cache, plan, memory check,
  signals, tables, manifest);
* :mod:`~sphconv.run.options`: the run's choices (``--particles`` selections, the
  registries' names, refusing a shrinking rerun);
* :mod:`~sphconv.run.progress`: the progress line;
* :mod:`~sphconv.run.executors`: where the groups run (in process, a process pool,
  dask).

The package exports nothing itself; import from its modules.
"""
