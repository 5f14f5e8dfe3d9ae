"""Study runs and configs shared by the test modules.

One reduced run of each committed study per test session, shared by the modules that
read it (test_paper_quick, test_stress, test_committed_results): the same command as
`make test` would otherwise run three times.

``reduced_run(name, tmp_path_factory)`` runs ``sphconv run`` on configs/<name>.toml (or
the file :data:`CONFIGS` names) with
the coarsest dx levels of :data:`REDUCED` and the minimum repeats (``--budget 0``) into a
session temporary folder the first time it is asked, and returns that folder.  A reader
may add files beside the tables (figures, a report) but must not change the tables.

``slow_smoke_config(tmp_path, budget_s)``: configs/smoke.toml with a larger timing
budget, so that a run lasts long enough to be killed mid-study.
"""
from pathlib import Path

from click.testing import CliRunner

from sphconv.cli.main import main

#: study -> dx levels kept: paper's 6 of 11 give the figures' slopes in seconds;
#: stress's 3 cover every scene's breakdown at the coarse end; paper2d's 4 of 8 (N up to
#: 6,561) and paper3d's 2 of 5 (N up to 1,331) give the claims that hold there in
#: seconds; stress_nd's coarsest its breakdowns.
#: cspm (the plugin example, examples/cspm/study.toml) keeps 3 of its 5 or 6 levels (over 100 cases).
REDUCED = {"paper": 6, "stress": 3, "paper2d": 4, "paper3d": 2, "stress_nd": 1, "cspm": 3}
#: Study files not in configs/.
CONFIGS = {"cspm": "examples/cspm/study.toml"}
_RUNS: dict[str, Path] = {}


def reduced_run(name: str, tmp_path_factory) -> Path:
    """The results folder of the reduced run of configs/<name>.toml (run once)."""
    if name not in _RUNS:
        out = tmp_path_factory.mktemp(f"{name}-reduced")
        cfg = CONFIGS.get(name, f"configs/{name}.toml")
        res = CliRunner().invoke(main, ["run", cfg, "--out", str(out), "-q",
                                        "--max-levels", str(REDUCED[name]), "--budget", "0"],
                                 catch_exceptions=False)
        assert res.exit_code == 0, res.output
        _RUNS[name] = out
    return _RUNS[name]


SMOKE = "configs/smoke.toml"


def slow_smoke_config(tmp_path: Path, budget_s: float) -> Path:
    """The smoke study with ``budget_s`` per case and up to 100000 repeats, written to
    ``tmp_path/slow.toml``: the same cases, each timed for about ``budget_s`` seconds."""
    text = Path(SMOKE).read_text()
    timing = "budget_s = 0.01, min_repeats = 2, max_repeats = 5"
    assert timing in text, "configs/smoke.toml changed its timing line"
    cfg = tmp_path / "slow.toml"
    cfg.write_text(text.replace(timing, f"budget_s = {budget_s}, min_repeats = 2, "
                                        "max_repeats = 100000"))
    return cfg


def as_in_a_new_process(module: str) -> None:
    """What a new `sphconv run` process starts from: ``module`` not yet imported, no
    plugin fingerprint or method computed yet (each is once per process, like the code
    version), so that a test can edit a user's module and run again."""
    import sys

    from sphconv.plugin.run import find_method
    from sphconv.plugin.discover import plugin_fingerprint, source_fingerprint

    sys.modules.pop(module, None)
    for cache in (source_fingerprint, plugin_fingerprint, find_method):
        cache.cache_clear()
