"""An unwritable Numba cache (issue 15, item 5): the first import of sphconv survives.

Each test copies the sphconv package into a temporary directory and runs Python in a
subprocess with PYTHONPATH there, HOME and XDG_CACHE_HOME unusable and NUMBA_CACHE_DIR
unset, so none of Numba's cache directories can be made.  The tests run as root in CI
and root ignores file modes, so "unwritable" is made the way that holds for every user:
each ``__pycache__`` of the copy, HOME and XDG_CACHE_HOME are regular files, where
``os.makedirs`` fails (a non-root run also makes the copy read-only with chmod).
"""
from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import sphconv

PACKAGE = Path(sphconv.__file__).parent

# a tiny 1D gradient: one routine compiles (a few seconds without a cache)
SCRIPT = """
import numpy as np
import sphconv
x = np.linspace(0.0, 1.0, 50)
dx = x[1] - x[0]
volume = np.full(50, dx)
r = sphconv.gradient("kgc", x, volume, 3.0 * x + 1.0, 1.3 * dx)
# kgc reproduces a linear field at every particle: only rounding (about 1e-15) is left
assert np.allclose(r.grad, 3.0, rtol=0, atol=1e-9), r.grad
print("ok")
"""


def _unwritable_copy(tmp_path: Path) -> Path:
    """The package copied to ``tmp_path/site/sphconv``, every ``__pycache__`` a file."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "sphconv",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    for d in [site / "sphconv", *(p for p in (site / "sphconv").rglob("*") if p.is_dir())]:
        (d / "__pycache__").write_text("not a directory\n")
    if os.getuid() != 0:
        for p in [site, *site.rglob("*")]:
            mode = p.stat().st_mode
            p.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    return site


def _env(tmp_path: Path, site: Path) -> dict:
    blocked = tmp_path / "blocked"          # a file: no directory can be made below it
    blocked.write_text("not a directory\n")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(site), HOME=str(blocked), XDG_CACHE_HOME=str(blocked / "c"),
               TMPDIR=str(tmp), MPLCONFIGDIR=str(tmp_path / "mpl"),
               PYTHONDONTWRITEBYTECODE="1")
    return env


def _run(env: dict, code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def _restore(site: Path) -> None:
    for p in [site, *site.rglob("*")]:      # so pytest can remove tmp_path
        if p.is_dir():
            p.chmod(p.stat().st_mode | stat.S_IWUSR)


@pytest.mark.slow
def test_unwritable_cache_falls_back_to_a_private_temporary_directory(tmp_path):
    site = _unwritable_copy(tmp_path)
    env = _env(tmp_path, site)
    try:
        first = _run(env, SCRIPT, tmp_path)
        assert first.returncode == 0, first.stderr
        assert first.stdout.strip() == "ok"
        assert "Traceback" not in first.stderr
        lines = [ln for ln in first.stderr.splitlines() if ln.startswith("sphconv:")]
        assert len(lines) == 1, first.stderr            # one message, not one per function
        assert "NUMBA_CACHE_DIR" in lines[0]
        cache = tmp_path / "tmp" / f"sphconv-numba-cache-{os.getuid()}"
        assert str(cache) in lines[0]
        assert stat.S_IMODE(cache.stat().st_mode) == 0o700
        assert list(cache.rglob("*.nbi")), "nothing was cached in the fallback directory"
        # the second process finds the fallback directory again and loads from it
        second = _run(env, SCRIPT, tmp_path)
        assert second.returncode == 0, second.stderr
        assert str(cache) in second.stderr
    finally:
        _restore(site)


def test_no_usable_directory_at_all_compiles_without_a_cache(tmp_path):
    site = _unwritable_copy(tmp_path)
    env = _env(tmp_path, site)
    # the temporary directory is a file too (tempfile.tempdir overrides TMPDIR)
    code = ("import tempfile; tempfile.tempdir = {!r}\n".format(str(tmp_path / "blocked"))
            + "import sphconv, sphconv.methods\nprint('ok')\n")
    try:
        run = _run(env, code, tmp_path)
        assert run.returncode == 0, run.stderr
        assert run.stdout.strip() == "ok"
        assert "Traceback" not in run.stderr
        lines = [ln for ln in run.stderr.splitlines() if ln.startswith("sphconv:")]
        assert len(lines) == 1, run.stderr
        assert "NUMBA_CACHE_DIR" in lines[0] and "not cached" in lines[0]
    finally:
        _restore(site)


def test_a_shared_directory_someone_else_could_write_is_refused(tmp_path):
    from sphconv import _jit
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    assert not _jit._private_dir(str(shared))
    not_dir = tmp_path / "file"
    not_dir.write_text("")
    assert not _jit._private_dir(str(not_dir))
    fresh = tmp_path / "fresh"
    assert _jit._private_dir(str(fresh))
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o700
