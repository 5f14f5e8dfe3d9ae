"""Sphinx configuration of sphconv's documentation (``make docs``).

The pages are the Markdown files of this folder (read by myst-parser), which also read
well on their own; api.md adds the reference of the public API from the docstrings
(autodoc, autosummary, numpydoc).  The build runs with ``-W --keep-going -n``: every
warning, a broken internal link or an unresolved name included, fails it.
"""
import os
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, ROOT)  # document the checkout, not some installed copy

import sphconv  # noqa: E402

project = "sphconv"
author = "the sphconv developers"
copyright = "the sphconv developers, MIT license"
release = version = sphconv.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]

# Markdown: headings get GitHub-style anchors down to level 4, so the links written for
# GitHub (page.md#8-fitting-the-observed-order) resolve in the site too, and a link to
# a heading or page that does not exist is a warning (hence an error under -W).
myst_heading_anchors = 4
myst_enable_extensions = ["colon_fence"]

# The API reference: autodoc reads the docstrings, numpydoc their sections.
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"           # the numpydoc Parameters sections give the types
autosummary_generate = False         # api.md lists the names itself; no stub pages
numpydoc_show_class_members = False  # members are documented by autodoc, once
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# -n (nitpicky): every cross-reference must resolve.  No network at build time, so no
# intersphinx inventories: names of the standard library, NumPy, pandas and Numba that
# docstrings and signatures mention cannot resolve here and are ignored by pattern.
# sphconv's own internal modules and classes (everything outside the documented API of
# api.md: sphconv, sphconv.plugin, sphconv.testing) are ignored the same way.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|pandas|pd|numba|pathlib|collections|typing|dataclasses)(\..*)?"),
    (r"py:.*", r"(ndarray|array_like|ArrayLike|Path|Callable|Iterable|Sequence|Mapping|optional)"),
    (r"py:.*", r"(str|int|float|bool|dict|list|tuple|None|object|callable|type)"),
    (r"py:.*", r"sphconv\.(?!plugin\b|testing\b)[a-z_.]+\.[A-Za-z_]+"),
    # Internal names the public docstrings point to (private helpers, the 1D spacing
    # rule, the volume rule of particle files): they are not part of the documented API.
    (r"py:(func|obj|mod|data)", r"(_[A-Za-z_]+|n_intervals|default_volumes)"),
]

# linkcheck: no network is available at build or run time, so external URLs are not
# checked (internal links are checked by myst during every build instead).
linkcheck_ignore = [r"https?://.*"]

html_theme = "pydata_sphinx_theme"
html_title = f"sphconv {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_static_path = []
