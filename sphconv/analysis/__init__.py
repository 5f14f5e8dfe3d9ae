"""Reading a run's tables: observed orders, work-precision fronts and the summary tables.

Everything here reads the tidy ``cases`` table that ``sphconv run`` writes and
returns new tables or Markdown; nothing is computed by the engine and nothing is
drawn.  The package exports nothing itself; import from its modules:

* :mod:`~sphconv.analysis.slopes`: seed-aggregated points, fit windows, slopes and
  Pareto fronts (``analyse``, ``fit_points``, ``slopes``, ``write_slopes``);
* :mod:`~sphconv.analysis.stats`: the log-log least-squares fit and Student's t;
* :mod:`~sphconv.analysis.series`: the series keys as readers name them (the layout
  parameters spelt out; ``key_text`` for a label), pandas-free;
* :mod:`~sphconv.analysis.cheapest` (cheapest.md) and
  :mod:`~sphconv.analysis.methods_table` (methods.md), built from the points;
* :mod:`~sphconv.analysis.write`: ``write_analysis``, every table at once (on top of
  the others, so none of them imports another's writer);
* :mod:`~sphconv.analysis.stability`: the status matrices of the stress studies.

Importing the package loads nothing (``sphconv.config`` loads ``series`` without
pandas).
"""
