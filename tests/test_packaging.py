"""Packaging (issue 15, item 7): the license, the project metadata, the py.typed marker
and shell completion."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:                                   # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_license_file_is_mit():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License")
    assert "Copyright (c) 2026 the sphconv developers" in text
    assert "Permission is hereby granted, free of charge" in text
    assert 'THE SOFTWARE IS PROVIDED "AS IS"' in text


def test_pyproject_declares_license_authors_and_classifiers():
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]
    assert PROJECT["authors"] == [{"name": "the sphconv developers"}]
    assert PROJECT["keywords"]
    classifiers = set(PROJECT["classifiers"])
    for wanted in ["Development Status :: 3 - Alpha",
                   "Intended Audience :: Science/Research",
                   "Operating System :: POSIX :: Linux",
                   "Programming Language :: Python :: 3",
                   "Programming Language :: Python :: 3.10",
                   "Programming Language :: Python :: 3.11",
                   "Programming Language :: Python :: 3.12",
                   "Topic :: Scientific/Engineering :: Physics"]:
        assert wanted in classifiers, wanted
    # the Python versions the classifiers claim are the ones requires-python admits
    assert PROJECT["requires-python"] == ">=3.10"


def test_py_typed_ships_as_package_data():
    assert (ROOT / "sphconv" / "py.typed").is_file()
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "py.typed" in setuptools["package-data"]["sphconv"]


@pytest.mark.parametrize("shell, marker", [
    ("bash", "complete -o nosort -F _sphconv_completion sphconv"),
    ("zsh", "#compdef sphconv"),
    ("fish", "complete --no-files --command sphconv"),
])
def test_shell_completion_script(shell, marker):
    env = dict(os.environ, _SPHCONV_COMPLETE=f"{shell}_source")
    # python -m sphconv names itself "sphconv", so click reads _SPHCONV_COMPLETE
    run = subprocess.run([sys.executable, "-m", "sphconv"], env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert marker in run.stdout


def _public_functions():
    import inspect

    import sphconv
    import sphconv.plugin
    import sphconv.testing

    for mod in (sphconv, sphconv.plugin, sphconv.testing):
        for name in mod.__all__:
            obj = getattr(mod, name)
            # functions written in Python (the jitted building blocks are Numba's)
            if inspect.isfunction(obj):
                yield f"{mod.__name__}.{name}", obj


def test_the_public_api_is_annotated():
    # py.typed promises types: every parameter and return of every public function
    import inspect

    found = dict(_public_functions())
    assert {"sphconv.gradient", "sphconv.prepare", "sphconv.plugin.method",
            "sphconv.testing.check_method"} <= set(found)
    for name, fn in found.items():
        sig = inspect.signature(fn)
        missing = [p.name for p in sig.parameters.values()
                   if p.annotation is inspect.Parameter.empty and p.kind is not p.VAR_KEYWORD]
        assert not missing, f"{name}: parameters without annotations: {missing}"
        assert sig.return_annotation is not inspect.Signature.empty, f"{name}: no return type"
