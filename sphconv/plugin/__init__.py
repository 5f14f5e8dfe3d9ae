"""Bring your own gradient method: the contract users write against (``sphconv.plugin``).

The contract and its building blocks live in :mod:`sphconv.plugin.contract` and are
re-exported here, so a plugin writes ``import sphconv.plugin`` and
``@sphconv.plugin.method(...)``.  :mod:`sphconv.plugin.discover` finds what a user
brings (``module:attr`` specs, entry points, fingerprints); :mod:`sphconv.plugin.run`
runs a user method as a registered method; :mod:`sphconv.plugin.pairs` builds its
neighbour map.
"""
from sphconv.plugin.contract import *  # noqa: F401,F403
from sphconv.plugin.contract import __all__  # noqa: F401
