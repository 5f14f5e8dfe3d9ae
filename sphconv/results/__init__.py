"""Results folders as data: the row schema, the files of a folder, and folders compared.

* :mod:`~sphconv.results.schema`: the columns of a row (``COLUMNS``), their types,
  ``result_row``/``failed_row`` and the schema version; pandas-free, and part of the
  cache key (a row is built here);
* :mod:`~sphconv.results.store`: ``Store`` (tables, manifest, case cache, per-particle
  files) and the one validating reader of a folder (``read_cases``,
  ``read_manifest``);
* :mod:`~sphconv.results.fileio` (atomic writes, write errors) and
  :mod:`~sphconv.results.lock` (one run per folder);
* :mod:`~sphconv.results.machine`: what a manifest records of the machine and the
  code;
* :mod:`~sphconv.results.compare` and :mod:`~sphconv.results.merge`: two folders
  compared, several merged.

The package exports nothing itself; import from its modules.
"""
