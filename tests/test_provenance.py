"""Provenance names the code that ran: the package's own checkout, never a foreign one.

Each test copies the sphconv package somewhere else and asks, in a fresh interpreter
importing that copy, what ``sphconv.results.machine`` records."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sphconv

PACKAGE = Path(sphconv.__file__).resolve().parent
pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(cwd, *args):
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=cwd,
                   check=True, capture_output=True)


def _copy_package(dest: Path) -> Path:
    shutil.copytree(PACKAGE, dest / "sphconv",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    return dest


def _provenance(site: Path) -> dict:
    code = ("import json, sphconv.results.machine as m; c, d = m.git_info(); "
            "print(json.dumps({'file': m.__file__, 'commit': c, 'dirty': d, "
            "'version': m.sphconv_version()}))")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], cwd=site, env=env, check=True,
                         capture_output=True, text=True).stdout
    info = json.loads(out)
    assert Path(info["file"]).resolve().is_relative_to(site.resolve())  # the copy ran
    return info


def _foreign_repo(root: Path) -> Path:
    root.mkdir()
    _git(root, "init", "-q")
    (root / "analysis.py").write_text("print('their code')\n")
    (root / ".gitignore").write_text(".venv/\n")
    _git(root, "add", ".")
    _git(root, "commit", "-q", "-m", "their project")
    return root


def test_an_installed_copy_inside_a_foreign_git_project_records_no_commit(tmp_path):
    repo = _foreign_repo(tmp_path / "theirs")
    site = _copy_package(repo / ".venv" / "lib" / "site-packages")
    info = _provenance(site)
    assert info["commit"] is None and info["dirty"] is None  # unknown, not their commit
    assert info["version"] == sphconv.__version__


def test_a_copy_outside_any_repository_has_unknown_dirtiness(tmp_path):
    site = _copy_package(tmp_path / "plain")
    info = _provenance(site)
    assert info["commit"] is None and info["dirty"] is None  # not False


def test_a_checkout_of_sphconv_records_its_commit_and_edits(tmp_path):
    repo = tmp_path / "clone"
    _copy_package(repo)
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "sphconv")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True,
                          text=True, check=True).stdout.strip()
    info = _provenance(repo)
    assert info["commit"] == head and info["dirty"] is False
    (repo / "notes.txt").write_text("outside the package: not the code that computes\n")
    assert _provenance(repo)["dirty"] is False
    with open(repo / "sphconv" / "util.py", "a") as fh:
        fh.write("# an edit\n")
    assert _provenance(repo)["dirty"] is True


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="needs CPU affinity (Linux)")
def test_the_core_count_is_the_processes_affinity_not_the_machines():
    code = ("import os, json; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}); "
            "from sphconv.results.machine import available_cores; print(available_cores())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"


def test_the_memory_estimate_uses_memavailable(monkeypatch, tmp_path):
    from sphconv.results import machine

    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal:  100 kB\nMemFree:  10 kB\nMemAvailable:  60 kB\n")
    real = Path

    def fake_path(p, *a):
        return real(meminfo) if str(p) == "/proc/meminfo" else real(p, *a)

    monkeypatch.setattr(machine, "Path", fake_path)
    assert machine.available_memory() == 60 * 1024  # not MemFree's 10 kB
