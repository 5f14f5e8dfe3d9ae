"""Study files: TOML text to a frozen, validated :class:`Study`.

Contract
--------
:func:`load_study` (a path) and :func:`parse_study` (the text) read a study file and
return a :class:`Study`: frozen dataclasses (its :class:`Scene` tuples, the ``[run]``
table as a dict), every value checked and normalised, every size it asks for bounded
by :mod:`sphconv.limits` before anything is built.  Nothing is computed: turning the
scenes into cases is :func:`sphconv.run.study.expand`'s.

A bad file raises :class:`sphconv.errors.ConfigError` whose message names

* the **file** (``path``; a TOML syntax error also gives the line and column),
* the **key path** of the bad value (``scenes[1].eta[2]``, ``defaults.kernel``,
  ``run.jobs``: a setting inherited from ``[defaults]`` is blamed there),
* what was given and **what is allowed**, with the closest valid name suggested
  (``did you mean 'cubic_spline'?``) where a name is wrong.

Modules
-------
``load``      the reader: ``Study``, ``Scene``, ``load_study``, ``parse_study``,
              ``reduced``, ``SCENE_KEYS``;
``scene``     one check per scene setting, taking ``dim`` where the allowed values
              depend on the dimension;
``sizes``     the sizes a scene asks for (dx levels, cases, support radius), checked
              before anything is built; the memory estimate of a case;
``run_table`` the ``[run]`` table and :data:`EXECUTORS`, the one list of executor names.

The generic checks that every reader of user values shares (numbers, names, lists,
key tables) are :mod:`sphconv.values`, on the ground floor.  This package imports
nothing from :mod:`sphconv.run` or :mod:`sphconv.cli` (the run package imports it);
of the figures and the claims it imports only their vocabularies, to check a study's
entries at load (:mod:`sphconv.plots.figures`, which imports no matplotlib, and
:mod:`sphconv.claims`, which loads pandas only when a claim is evaluated).

Exports
-------
``load_study``, ``parse_study``, ``reduced``, ``Study``, ``Scene``, ``SCENE_KEYS``,
``EXECUTORS``.
"""
from __future__ import annotations

from sphconv.config.load import SCENE_KEYS, Scene, Study, load_study, parse_study, reduced
from sphconv.config.run_table import EXECUTORS

__all__ = ["load_study", "parse_study", "reduced", "Study", "Scene", "SCENE_KEYS", "EXECUTORS"]
