"""Configuration errors name the file, the key path, what was given and what is allowed."""
import pytest

from sphconv.config import load_study, parse_study
from sphconv.errors import ConfigError
from sphconv.study import expand

GOOD = """
[study]
name = "t"
[[scenes]]
name = "s"
functions = [{ name = "power", p = 2 }]
methods = ["kgc", "rk2"]
eta = [1.0, 2.0]
dx = { start = 0.1, ratio = 0.5, levels = 3 }
"""


def _err(text):
    with pytest.raises(ConfigError) as e:
        parse_study(text, "cfg.toml")
    return str(e.value)


def test_good_config_expands_to_the_product():
    study = parse_study(GOOD)
    rows, unique = expand(study)
    assert len(rows) == len(unique) == 2 * 2 * 3
    assert sorted({c.dx for c in unique}) == pytest.approx([0.025, 0.05, 0.1])


def test_per_method_eta_runs_only_what_each_method_asks():
    text = GOOD.replace("eta = [1.0, 2.0]", "eta = { kgc = [1.0], rk2 = [1.0, 2.0, 3.0] }")
    _, unique = expand(parse_study(text))
    assert sorted((c.method, c.eta) for c in unique if c.dx == 0.1) == [
        ("kgc", 1.0), ("rk2", 1.0), ("rk2", 2.0), ("rk2", 3.0)]


def test_identical_cases_across_scenes_are_merged():
    text = GOOD + GOOD.split("[study]\nname = \"t\"")[1].replace('name = "s"', 'name = "s2"')
    rows, unique = expand(parse_study(text))
    assert len(rows) == 2 * len(unique)


def test_seeds_only_multiply_seeded_layouts():
    text = GOOD.replace('dx = {', 'seeds = [0, 1, 2]\ndx = {')
    _, unique = expand(parse_study(text))
    assert {c.seed for c in unique} == {0}  # nodes are deterministic: one seed is enough
    _, unique = expand(parse_study(text.replace('seeds', 'layout = "jittered"\nseeds')))
    assert {c.seed for c in unique} == {0, 1, 2}


@pytest.mark.parametrize("old,new,where,what", [
    ('methods = ["kgc", "rk2"]', 'methods = ["kgc", "rk22"]', "scenes[0].methods[1]", "did you mean 'rk2'"),
    ("eta = [1.0, 2.0]", "eta = [1.0, -2.0]", "scenes[0].eta[1]", "positive"),
    ("eta = [1.0, 2.0]", 'eta = [1.0, "two"]', "scenes[0].eta[1]", "expected a number"),
    ("eta = [1.0, 2.0]", "eta = [1.0, nan]", "scenes[0].eta[1]", "finite"),
    ("eta = [1.0, 2.0]", "eta = [1.0, inf]", "scenes[0].eta[1]", "finite"),
    ('name = "s"', 'name = "s"\nlayuot = "nodes"', "scenes[0].layuot", "did you mean 'layout'"),
    ('name = "s"', 'name = "s"\nlayout = "node"', "scenes[0].layout", "did you mean 'nodes'"),
    ('name = "s"', 'name = "s"\nkernel = "cubic"', "scenes[0].kernel", "cubic_spline"),
    ('name = "s"', 'name = "s"\nkappa = 0', "scenes[0].kappa", "positive"),
    ('name = "s"', 'name = "s"\ndomain = [2.0, 0.0]', "scenes[0].domain", "reversed"),
    ('name = "s"', 'name = "s"\ndomain = [1.0, 1.0]', "scenes[0].domain", "empty"),
    ("dx = { start = 0.1, ratio = 0.5, levels = 3 }", "dx = [0.1, 0.0]", "scenes[0].dx[1]", "positive"),
    ("dx = { start = 0.1, ratio = 0.5, levels = 3 }", "dx = [5.0]", "scenes[0].dx[0]", "larger than the domain"),
    ("dx = { start = 0.1, ratio = 0.5, levels = 3 }", "dx = [0.3]", "scenes[0].dx[0]", "whole number"),
    ("dx = { start = 0.1, ratio = 0.5, levels = 3 }", "dx = { start = 0.1, levels = 0 }", "scenes[0].dx.levels", ">= 1"),
    ("dx = { start = 0.1, ratio = 0.5, levels = 3 }", "dx = { start = 0.1, ratio = 2.0, levels = 3 }", "scenes[0].dx.ratio", "< 1"),
    ('functions = [{ name = "power", p = 2 }]', 'functions = [{ name = "powr" }]', "scenes[0].functions[0].name", "did you mean 'power'"),
    ('functions = [{ name = "power", p = 2 }]', 'functions = [{ name = "power", q = 2 }]', "scenes[0].functions[0]", "unknown parameter 'q'"),
    ('functions = [{ name = "power", p = 2 }]', 'functions = [{ name = "power", p = 2.5 }]', "scenes[0].functions[0]", "whole number"),
    ('functions = [{ name = "power", p = 2 }]', 'functions = [{ name = "tanh", width = 0 }]', "scenes[0].functions[0]", "positive"),
    ('name = "s"', 'name = "s"\ntiming = { budget = 1 }', "scenes[0].timing.budget", "did you mean 'budget_s'"),
    ('name = "s"', 'name = "s"\njitter = 0.5\nlayout = "jittered"', "scenes[0].jitter", "< 0.5"),
    ('eta = [1.0, 2.0]', 'eta = { kgc = [1.0] }', "scenes[0].eta", "rk2"),
    ('[study]', '[studdy]', "studdy", "did you mean 'study'"),
])
def test_errors_name_the_key_and_what_is_allowed(old, new, where, what):
    assert old in GOOD
    msg = _err(GOOD.replace(old, new))
    assert msg.startswith("cfg.toml: "), msg
    assert where in msg, msg
    assert what in msg, msg


def test_toml_syntax_error_gives_line_and_column():
    msg = _err(GOOD.replace("[[scenes]]", "[[scenes]"))
    assert "line 4" in msg and "column" in msg, msg


def test_missing_required_keys():
    assert "missing required key 'methods'" in _err(GOOD.replace('methods = ["kgc", "rk2"]', ""))
    assert "[study]" in _err(GOOD.replace('[study]\nname = "t"', ""))
    assert "no [[scenes]]" in _err('[study]\nname = "t"\n')


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_study(tmp_path / "nope.toml")


def test_shipped_configs_load():
    for name in ("configs/smoke.toml", "configs/paper.toml"):
        study = load_study(name)
        assert study.scenes
