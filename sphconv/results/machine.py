"""Where a result was computed: versions, git commit, CPU, instruction sets, C library.

Contract
--------
``machine_info()`` returns the flat dict that every manifest records (``Store`` spreads
it into manifest.json) and ``sphconv info`` prints; the readers below are its parts,
public so that benchmarks/ records the same things the same way.  Each is cheap: the
only subprocesses are the git calls of ``git_info``; /proc/cpuinfo is read once.

The code's identity is the package's own (``sphconv_version``, and ``git_info`` only
when the package's source directory is tracked by a git checkout); a study's cases
are keyed by the hash of the sources themselves (``sphconv.run.study.code_version``).
Nothing here raises on a machine that lacks a source: the value is then ``None``.

What decides whether two machines give the same numbers (see ``sphconv.fields.registry``):

* ``cpu_flags``: the CPU's vector and FMA instruction sets (``cpu_flags()``);
* ``numpy_simd_baseline`` / ``numpy_simd_dispatch``: the SIMD targets NumPy was built
  for and the ones it dispatches to on this CPU (``numpy_simd()``);
* ``numpy_cpu_features``: every CPU feature NumPy detected at run time;
* ``libc``: the C library and its version, whose sin, cos, exp, tanh the test
  functions call (``libc()``);
* ``numba_svml``: whether Numba vectorises math functions with Intel SVML.
"""
from __future__ import annotations

import functools
import os
import platform
import socket
import subprocess
import sys
from pathlib import Path

from sphconv._jit import numba_svml  # with Numba's other settings; re-exported

__all__ = ["machine_info", "git_info", "source_checkout", "sphconv_version", "available_cores",
           "available_memory", "cpu_model", "cpu_flags", "numpy_simd", "libc",
           "threading_layer", "numba_svml", "SIMD_FLAG_PREFIXES"]

#: /proc/cpuinfo flags kept by ``cpu_flags``: those naming a vector or fused-multiply-add
#: instruction set (x86: sse*, ssse3, pni = SSE3, avx*, fma*, f16c, amx*; Arm: asimd*,
#: sve*).  The other flags (power management, virtualisation, security) cannot change a
#: floating-point result.
SIMD_FLAG_PREFIXES = ("sse", "ssse", "pni", "avx", "fma", "f16c", "amx", "asimd", "sve")

_PACKAGE = Path(__file__).resolve().parent.parent


def _git(args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10)


def source_checkout() -> Path | None:
    """The root of the git checkout that holds sphconv's own sources, or None.

    Only a repository that *tracks* the package's files counts: a clone or an editable
    install of sphconv.  A copy installed into site-packages, even inside somebody
    else's git project (a virtual environment in their work tree), is not tracked by
    that project, so it has no checkout and records no commit.
    """
    try:
        top = _git(["rev-parse", "--show-toplevel"], _PACKAGE)
        if top.returncode != 0 or not top.stdout.strip():
            return None
        root = Path(top.stdout.strip()).resolve()
        rel = (_PACKAGE / "__init__.py").relative_to(root).as_posix()
        tracked = _git(["ls-files", "--error-unmatch", "--", rel], root)
        return root if tracked.returncode == 0 else None
    except (OSError, ValueError, subprocess.SubprocessError):
        return None


def git_info(pathspec: str | None = None) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of sphconv's own source checkout (``source_checkout``).

    ``commit`` is the full hash of HEAD; ``dirty`` is True when ``git status`` lists a
    change under ``pathspec`` (relative to the checkout's root; default: the package
    directory, the code that computes).  Both None, meaning unknown, where sphconv is
    not a git checkout (an installed copy) or git is absent: never False by default.
    """
    root = source_checkout()
    if root is None:
        return None, None
    spec = pathspec if pathspec is not None else _PACKAGE.relative_to(root).as_posix()
    try:
        commit = _git(["rev-parse", "HEAD"], root).stdout.strip() or None
        status = _git(["status", "--porcelain", "--", spec], root)
        dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit, dirty


def sphconv_version() -> str:
    """The version of the sphconv that is running: its distribution's metadata when it
    was installed (pip), else the package's ``__version__``."""
    from importlib import metadata

    from sphconv import __version__

    try:
        dist = metadata.distribution("sphconv")
        files = dist.locate_file("sphconv/__init__.py")
        if Path(files).resolve() == (_PACKAGE / "__init__.py"):
            return dist.version
    except (metadata.PackageNotFoundError, OSError, TypeError):
        pass
    return __version__


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, e.g. under SLURM or taskset),
    at least 1; ``os.cpu_count()`` counts the machine's, which may be more."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation without swapping: ``MemAvailable``
    of /proc/meminfo (free memory plus the page cache and buffers the kernel can drop),
    else free pages; None where neither is known."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return None


@functools.lru_cache(maxsize=1)
def _cpuinfo() -> dict:
    """The first processor's ``key: value`` lines of /proc/cpuinfo ({} where absent)."""
    out: dict = {}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        if not line.strip():
            if out:
                break  # the end of the first processor's block
            continue
        key, _, value = line.partition(":")
        out.setdefault(key.strip(), value.strip())
    return out


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else what ``platform`` knows."""
    return _cpuinfo().get("model name") or platform.processor() or platform.machine()


def cpu_flags() -> str | None:
    """The SIMD-relevant CPU flags (``SIMD_FLAG_PREFIXES``), sorted, space-separated;
    None where /proc/cpuinfo has no flags line (not Linux)."""
    info = _cpuinfo()
    flags = info.get("flags") or info.get("Features")  # x86 / Arm spelling
    if flags is None:
        return None
    return " ".join(sorted(f for f in flags.split() if f.startswith(SIMD_FLAG_PREFIXES)))


def numpy_simd() -> dict:
    """NumPy's SIMD set-up on this CPU: ``numpy_simd_baseline`` (targets it was compiled
    for, always used), ``numpy_simd_dispatch`` (optional targets this CPU runs) and
    ``numpy_cpu_features`` (every feature it detected), each space-separated."""
    import numpy

    simd = numpy.show_config(mode="dicts").get("SIMD Extensions", {})
    try:  # private, but the only place numpy exposes the features it detected
        from numpy._core._multiarray_umath import __cpu_features__ as features
        detected = " ".join(k for k, on in features.items() if on)
    except ImportError:
        detected = None
    return {"numpy_simd_baseline": " ".join(simd.get("baseline", [])) or None,
            "numpy_simd_dispatch": " ".join(simd.get("found", [])) or None,
            "numpy_cpu_features": detected}


def libc() -> str | None:
    """The C library and its version, e.g. "glibc 2.36" (None where unknown)."""
    name, version = platform.libc_ver()
    return f"{name} {version}".strip() or None


def threading_layer() -> str | None:
    """Numba's threading layer, or None before any parallel function has run."""
    import numba

    try:
        return numba.threading_layer()
    except ValueError:  # no parallel function has run yet
        return None


def machine_info() -> dict:
    """Versions, git commit, machine, instruction sets and thread count (module docstring).

    Keys: sphconv_version, git_commit, git_dirty, python, numpy, numba, llvmlite, pandas,
    pyarrow, cpu, cores (this process's affinity), machine_cores, threads, threading_layer, host,
    platform, cpu_flags,
    numpy_simd_baseline, numpy_simd_dispatch, numpy_cpu_features, libc, numba_svml.
    """
    import llvmlite
    import numba
    import numpy
    import pandas
    import pyarrow

    commit, dirty = git_info()
    return {
        "sphconv_version": sphconv_version(),
        "git_commit": commit,
        "git_dirty": dirty,
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "pandas": pandas.__version__,
        "pyarrow": pyarrow.__version__,
        "cpu": cpu_model(),
        "cores": available_cores(),
        "machine_cores": os.cpu_count(),
        "threads": numba.get_num_threads(),
        "threading_layer": threading_layer(),
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "cpu_flags": cpu_flags(),
        **numpy_simd(),
        "libc": libc(),
        "numba_svml": numba_svml(),
    }
