"""Command-line options and selectors: every bad value is refused with exit 2 and a
message naming the option, never accepted silently or shown as a traceback.

The option tests walk every command's declared options (a new numeric or path option
is covered without a new test); the selector tests walk every key of ``--particles``
(the case columns and the layout parameters) and its registry.
"""
import math

import click
import pytest
from click.testing import CliRunner

from sphconv.cli.main import main
from sphconv.results.schema import COLUMNS
from sphconv.run.options import parse_particles_filter, select_particles
from sphconv.errors import UserError

SMOKE = "configs/smoke.toml"


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _options(kind):
    """(command, option name) of every option whose type is an instance of ``kind``."""
    out = []
    for name, cmd in main.commands.items():
        for p in cmd.params:
            if isinstance(p, click.Option) and isinstance(p.type, kind) and not p.is_flag:
                out.append((name, p.opts[0]))
    return out


def _usage(cmd, option, value):
    """Invoke ``cmd option=value`` with whatever else the command needs."""
    args = {"run": ["run", SMOKE, "--dry-run"], "check": ["check"], "plot": ["plot"],
            "matrix": ["matrix"]}.get(cmd, [cmd])
    return _invoke(*args, f"{option}={value}")


@pytest.mark.parametrize("cmd,option", _options(click.types.FloatParamType))
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
def test_every_number_option_refuses_nan_and_inf(cmd, option, value):
    res = _usage(cmd, option, value)
    assert res.exit_code == 2, res.output
    assert option in res.output and "Traceback" not in res.output


def test_there_are_number_options_to_check():
    assert ("run", "--budget") in _options(click.types.FloatParamType)


@pytest.mark.parametrize("cmd,option", [(c, o) for c, o in _options(click.IntRange)])
def test_every_count_option_has_a_cap(cmd, option):
    # A count without an upper bound would start 10^12 workers or retries; --threads is
    # capped by Numba's thread count at run time and --max-levels keeps what there is.
    param = next(p for p in main.commands[cmd].params if p.opts[0] == option)
    if option in ("--threads", "--max-levels"):
        return
    assert param.type.max is not None, option
    res = _usage(cmd, option, 10 ** 12)
    assert res.exit_code == 2 and option in res.output, res.output


@pytest.mark.parametrize("cmd,option", _options(click.Path))
def test_every_path_option_refuses_an_empty_path(cmd, option, tmp_path):
    res = _usage(cmd, option, "")
    assert res.exit_code == 2, res.output
    assert option in res.output and "empty" in res.output


@pytest.mark.parametrize("cmd", ["plot", "check", "matrix"])
def test_an_empty_results_folder_argument_is_refused(cmd):
    res = _invoke(cmd, "")  # not silently the most recent folder under results/
    assert res.exit_code == 2 and "empty" in res.output, res.output


# ------------------------------------------------------------------ --particles


_NAMED = {"method": "rk22", "kernel": "cubic", "function_name": "powr", "layout": "node",
          "volumes": "voronio", "singular": "fallbak", "base": "nodez"}
_NUMBERS = [c.name for c in COLUMNS if c.group == "case" and c.dtype == "float"]


@pytest.mark.parametrize("key,value", sorted(_NAMED.items()))
def test_a_misspelled_name_is_refused_with_the_allowed_names(key, value):
    res = _invoke("run", SMOKE, "--dry-run", "--particles", f"{key}={value}")
    assert res.exit_code == 2, res.output
    assert "--particles" in res.output and "did you mean" in res.output, res.output
    assert "Traceback" not in res.output


@pytest.mark.parametrize("key", _NUMBERS + ["jitter", "ratio", "gap", "seed"])
@pytest.mark.parametrize("value", ["abc", "nan", "inf", ""])
def test_a_number_selector_takes_only_finite_numbers(key, value):
    with pytest.raises(UserError, match=rf"--particles: {key}="):
        parse_particles_filter(f"{key}={value}")


@pytest.mark.parametrize("text", ["jitter=0.7", "gap=2", "ratio=-1", "seed=1.5"])
def test_a_value_outside_what_the_key_allows_is_refused(text):
    with pytest.raises(UserError, match="--particles: " + text.split("=")[0]):
        parse_particles_filter(text)


@pytest.mark.parametrize("text,named", [
    ("eta=7", "its eta values: 1, 2, 3"),
    ("method=rk6", "its method values: cgck, kgc, rk1, rk2, sph"),
    ("function=power(p=9)", "its function values: power(p=2), power(p=3)"),
    ("jitter=0.25", "no layout of the study takes it"),
    ("method=sph,eta=3", "no case meets them all together"),
])
def test_a_selector_that_matches_nothing_is_refused(text, named):
    res = _invoke("run", SMOKE, "--dry-run", "--particles", text)
    assert res.exit_code == 2, res.output
    assert named in res.output and "--particles" in res.output, res.output


def test_a_selector_picks_what_it_names():
    from sphconv.config.load import load_study
    from sphconv.run.study import expand

    _, unique = expand(load_study(SMOKE))
    hit = select_particles(parse_particles_filter("method=rk2,eta=2,dx=0.05"), unique)
    assert hit and all(c.method == "rk2" and c.eta == 2.0 and math.isclose(c.dx, 0.05)
                       for c in hit)
    assert select_particles(parse_particles_filter("all"), unique) == set(unique)
    assert select_particles(None, unique) == set()


# ------------------------------------------------------------------ --max-levels


TINY = """
[study]
name = "tiny"
[[scenes]]
name = "s"
functions = ["power"]
methods = ["kgc"]
eta = [2.0]
dx = { start = 0.5, ratio = 0.5, levels = 3 }
"""


def test_a_reduced_run_never_shrinks_the_tables_of_a_fuller_one(tmp_path):
    """Refused (exit 2), the tables byte for byte as they were; the same or a fuller
    run into the folder, or the reduced run elsewhere, goes ahead."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)

    def run(out, *levels):
        return _invoke("run", cfg, "--out", tmp_path / out, "-q", "--budget", 0,
                       *(("--max-levels", *levels) if levels else ()))

    assert run("full").exit_code == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "full").glob("cases.*")}
    res = run("full", 1)
    assert res.exit_code == 2, res.output
    assert "would shrink them to 1, dropping 2" in res.output and "--out" in res.output
    assert {p.name: p.read_bytes() for p in (tmp_path / "full").glob("cases.*")} == before
    for levels in (1, 1, 2):  # the same reduced run twice, then a fuller one
        assert run("reduced", levels).exit_code == 0
    res = run("reduced", 1)
    assert res.exit_code == 2 and "would shrink" in res.output  # 2 levels -> 1
    assert run("full", 3).exit_code == 0  # three levels are the whole study: nothing lost
