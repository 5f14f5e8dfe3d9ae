"""The figures of a finished run, drawn from its tables.

* :mod:`~sphconv.plots.figures`: the figure vocabulary (kinds, styles, file names) and
  the validation of a scene's ``figures`` entries; it does not import matplotlib, so
  loading a study (which validates them) stays light;
* :mod:`~sphconv.plots.draw`: ``plot_results``, every figure of every scene, and the
  registry of drawing functions ``FIGURES``;
* :mod:`~sphconv.plots.parts`, :mod:`~sphconv.plots.classes`,
  :mod:`~sphconv.plots.maps`: the shared pieces, the per-class panels and the
  per-particle maps.

The package exports nothing itself, and importing it imports no matplotlib: the
drawing modules do, on :class:`matplotlib.figure.Figure` objects, without selecting a
backend.
"""
