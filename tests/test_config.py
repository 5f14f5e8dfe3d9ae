"""Configuration errors name the file, the key path, what was given and what is allowed."""
import subprocess
import sys
from pathlib import Path

import pytest

from sphconv.config.load import load_study, parse_study
from sphconv.errors import ConfigError
from sphconv.run.study import expand

ROOT = Path(__file__).resolve().parent.parent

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
    ('name = "s"', 'name = "s"\njitter = 0.5\nlayout = "jittered"', "scenes[0].jitter", "[0, 0.5)"),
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


# ------------------------------------------------------------------ validators


def test_errors_keep_the_key_and_gain_the_file():
    # a validator raises with the key only; parse_study adds the file, keeping the key
    with pytest.raises(ConfigError) as e:
        parse_study(GOOD.replace("eta = [1.0, 2.0]", "eta = [1.0, -2.0]"), "cfg.toml")
    assert (e.value.path, e.value.key) == ("cfg.toml", "scenes[0].eta[1]")
    assert str(e.value) == "cfg.toml: scenes[0].eta[1]: must be positive; got -2.0"
    # the same holds for the claims' and the figures' validators, called from config.py
    bad_claim = GOOD + '[[scenes.expect]]\nkind = "slop"\nclaim = "c"\n'
    with pytest.raises(ConfigError, match=r"^cfg\.toml: scenes\[0\]\.expect\[0\]\.kind: "
                                          r"unknown kind 'slop' \(did you mean 'slope'\?\)") as e:
        parse_study(bad_claim, "cfg.toml")
    assert e.value.key == "scenes[0].expect[0].kind"
    with pytest.raises(ConfigError, match=r"^cfg\.toml: scenes\[0\]\.figures\[0\]\.kind: "
                                          r"unknown figure kind 'rmse_dz'"):
        parse_study(GOOD.replace('name = "s"', 'name = "s"\nfigures = ["rmse_dz"]'), "cfg.toml")


@pytest.mark.parametrize("old,new,where,what", [
    ('name = "s"', 'name = "s"\ndomain = 2.0', "scenes[0].domain", "expected [a, b]"),
    ('name = "s"', 'name = "s"\ndomain = [0.0, "b"]', "scenes[0].domain[1]", "expected a number"),
    ('[study]\nname = "t"', '[study]\nname = "t"\n[run]\nexclusive_timing = 1',
     "run.exclusive_timing", "true or false"),
    ('[study]\nname = "t"', '[study]\nname = "t"\n[run]\njobs = 0', "run.jobs", ">= 1"),
    ('[study]\nname = "t"', '[study]\nname = "t"\n[run]\nexecutor = "dusk"', "run.executor",
     "did you mean 'dask'"),
    ('[study]\nname = "t"', '[study]\nname = "t"\n[defaults]\nkernal = "cubic_spline"',
     "defaults.kernal", "did you mean 'kernel'"),
    ('methods = ["kgc", "rk2"]', 'methods = ["kgc", 3]', "scenes[0].methods[1]", "expected one of"),
    ('name = "s"', 'name = "s/x"', "scenes[0].name", "scene names may hold"),
])
def test_more_errors_name_the_key(old, new, where, what):
    assert old in GOOD
    msg = _err(GOOD.replace(old, new))
    assert msg.startswith(f"cfg.toml: {where}: "), msg
    assert what in msg, msg


def _imported_by_loading(config="configs/paper.toml"):
    """The heavy modules a fresh interpreter holds after loading ``config``."""
    code = ("import sys; from sphconv.config.load import load_study; "
            f"load_study({config!r}); "
            "print(' '.join(m for m in ('matplotlib', 'pandas') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, check=True)
    return done.stdout.split()


def test_loading_a_study_imports_neither_matplotlib_nor_pandas():
    assert _imported_by_loading() == []


def test_the_config_package_exports_the_reader_and_never_imports_the_runner():
    """``from sphconv.config import load_study`` (the README's) is the reader itself, and
    importing the package loads nothing of sphconv.run or sphconv.cli (the run package
    imports config, never the other way: issue 22's config <-> study cycle)."""
    import sphconv.config
    from sphconv.config import load
    from sphconv.config import load_study, parse_study

    assert load_study is load.load_study and parse_study is load.parse_study
    assert set(sphconv.config.__all__) <= set(dir(sphconv.config))
    code = ("import sys; import sphconv.config; "
            "print(' '.join(m for m in sys.modules if m.startswith(('sphconv.run', "
            "'sphconv.cli'))))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, check=True)
    assert done.stdout.split() == []


def test_one_list_of_executors():
    """The [run] table, the command line and make_executor share one list of names."""
    import click

    from sphconv.cli.main import main
    from sphconv.config import EXECUTORS
    from sphconv.run import executors

    assert executors.EXECUTORS is EXECUTORS
    option = next(o for o in main.commands["run"].params if o.name == "executor")
    assert isinstance(option.type, click.Choice) and tuple(option.type.choices) == EXECUTORS
    for bad in ("threads", "Dask"):
        with pytest.raises(ConfigError, match="run.executor"):
            parse_study(GOOD + f'\n[run]\nexecutor = "{bad}"\n')


# ------------------------------------------------------------------ layout parameters


JITTERED = GOOD.replace('dx = {', 'layout = "jittered"\ndx = {')


def test_every_layout_parameter_is_a_scene_key_with_the_registry_default():
    from sphconv.config.load import SCENE_KEYS
    from sphconv.particles import LAYOUTS

    for entry in LAYOUTS.values():
        for p in (p for form in entry.forms for p in form.params):
            assert p.name in SCENE_KEYS
    scene = parse_study(JITTERED).scenes[0]
    assert scene.layout_params == ('{"base": "nodes", "jitter": 0.25}',)  # the defaults


def test_a_list_sweeps_jitter_and_only_what_may_be_swept():
    scene = parse_study(JITTERED.replace('name = "s"', 'name = "s"\njitter = [0.1, 0.45]\n'
                                         'base = "cells"')).scenes[0]
    assert scene.layout_params == ('{"base": "cells", "jitter": 0.1}',
                                   '{"base": "cells", "jitter": 0.45}')
    _, unique = expand(parse_study(JITTERED.replace('name = "s"', 'name = "s"\njitter = [0.1, 0.45]')))
    assert len(unique) == 2 * 2 * 2 * 3  # the product grows by the two jitters
    graded = GOOD.replace('dx = {', 'layout = "graded"\nratio = [1.1, 1.2]\ndx = {')
    assert "takes one value" in _err(graded) and "scenes[0].ratio" in _err(graded)


@pytest.mark.parametrize("line,where,what", [
    ('jitter = [0.1, 0.7]', "scenes[0].jitter[1]", "[0, 0.5)"),
    ('jitter = "a lot"', "scenes[0].jitter", "jitter must be"),
    ('base = "grid"', "scenes[0].base", "one of 'nodes', 'cells'"),
    ('jitter = []', "scenes[0].jitter", "must not be empty"),
])
def test_layout_parameter_errors_name_the_key(line, where, what):
    msg = _err(JITTERED.replace('name = "s"', f'name = "s"\n{line}'))
    assert msg.startswith("cfg.toml: ") and where in msg and what in msg, msg


def test_parameters_of_other_layouts_are_ignored():
    # [defaults] may set jitter for every scene; a nodes scene does not take it
    scene = parse_study(GOOD.replace('name = "s"', 'name = "s"\njitter = 0.1')).scenes[0]
    assert scene.layout_params == ("{}",)


@pytest.mark.parametrize("name", ["paper", "stress"])
def test_shipped_configs_give_the_committed_cases(name):
    """The study files read as before: the cases of configs/<name>.toml, in order, are
    those of the committed results/<name> (read through the one reader)."""
    from sphconv.results.schema import CASE_COLUMNS
    from sphconv.results.store import read_cases

    rows, _ = expand(load_study(f"configs/{name}.toml"))
    committed = read_cases(f"results/{name}")
    want = [(scene, *(case.columns()[c] for c in CASE_COLUMNS)) for scene, case in rows]
    have = list(committed[["scene", *CASE_COLUMNS]].astype(object)
                .itertuples(index=False, name=None))
    assert len(have) == len(want)
    assert have == want


# ------------------------------------------------------------------ every table, every cap
# Issue 12, class 1 and 7: the key an error names is the one to change, in every table
# of the file; every size a study asks for is capped (sphconv.limits) before anything is
# built.  The document is data (tests/toml_text.py writes it), so the tests walk it.

import copy  # noqa: E402

from toml_text import toml_document  # noqa: E402

FULL = {
    "study": {"name": "t", "description": "every table"},
    "defaults": {"timing": {"budget_s": 0.0}, "kernel": "cubic_spline"},
    "run": {"jobs": 1},
    "scenes": [{
        "name": "s",
        "functions": [{"name": "power", "p": 2}],
        "methods": ["kgc", "rk2"],
        "eta": {"kgc": [1.0], "rk2": [2.0]},
        "dx": {"start": 0.1, "ratio": 0.5, "levels": 2},
        "timing": {"min_repeats": 1},
        "figures": [{"kind": "rmse_dx"}],
        "expect": [{"kind": "slope", "claim": "c", "select": {"method": "kgc"},
                    "range": [1.0, 2.0]}],
    }],
}


def _tables(node, path=()):
    """The path of every table in ``node`` (a list item as its index)."""
    if isinstance(node, dict):
        yield path
        items = node.items()
    elif isinstance(node, list):
        items = enumerate(node)
    else:
        return
    for k, v in items:
        yield from _tables(v, (*path, k))


def _key(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _at(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def _error(doc):
    with pytest.raises(ConfigError) as e:
        parse_study(toml_document(doc), "cfg.toml")
    return e.value


def test_the_full_document_is_valid():
    assert len(expand(parse_study(toml_document(FULL)))[0]) == 2 * 2


@pytest.mark.parametrize("path", [p for p in _tables(FULL)], ids=_key)
def test_an_unknown_key_is_named_in_every_table(path):
    doc = copy.deepcopy(FULL)
    _at(doc, path)["zzz_unknown"] = 1
    err = _error(doc)
    assert err.key == _key((*path, "zzz_unknown")), str(err)
    assert "zzz_unknown" in err.message and "allowed" in err.message, str(err)


LISTS = ["functions", "methods", "kernel", "seeds", "figures", "expect", "jitter", "eta", "dx"]


@pytest.mark.parametrize("key", LISTS)
def test_a_table_where_a_list_belongs_names_that_key(key):
    doc = copy.deepcopy(FULL)
    doc["scenes"][0].update({"layout": "jittered"})
    doc["scenes"][0][key] = {"zzz": [1.0]}  # eta and dx take tables of their own kind
    err = _error(doc)
    assert err.key is not None and err.key.startswith(f"scenes[0].{key}"), str(err)
    assert "[0]" not in err.key[len("scenes[0]"):], str(err)  # not an item that is not there


@pytest.mark.parametrize("param,value,what", [
    ("p", 2.5, "whole number"), ("p", 10 ** 6, "[0, 1000]"), ("c", "one", "finite real"),
    ("scale", float("nan"), "finite"), ("zzz", 1, "unknown parameter 'zzz'"),
])
def test_a_function_parameter_is_named_at_its_key(param, value, what):
    doc = copy.deepcopy(FULL)
    doc["scenes"][0]["functions"] = [{"name": "power", param: value}]
    err = _error(doc)
    assert err.key == f"scenes[0].functions[0].{param}" and what in err.message, str(err)


def test_a_per_scene_key_in_defaults_says_so():
    doc = copy.deepcopy(FULL)
    doc["defaults"]["title"] = "x"
    assert "set per scene" in _error(doc).message


def test_an_empty_out_is_refused():
    doc = copy.deepcopy(FULL)
    doc["study"]["out"] = " "
    assert _error(doc).key == "study.out"


@pytest.mark.parametrize("settings,key,allowed", [
    ({"dx": {"start": 0.1, "levels": 101}}, "dx.levels", "<= 100"),
    ({"dx": {"start": 0.1, "levels": 40}}, "dx.levels", "levels = 27 or fewer"),  # 20 * 2^26
    ({"dx": {"start": 0.1, "ratio": 1e-300, "levels": 2}}, "dx.levels", "levels = 1 or fewer"),
    ({"dx": [2.0 / 2 ** 32]}, "dx[0]", "2,147,483,648 allowed"),
    ({"dx": [5e-324]}, "dx[0]", "allowed"),
    ({"domain": [-1e308, 1e308]}, "domain", "overflows"),
    ({"domain": [1e16, 1e16 + 4.0]}, "dx.start", "float64 resolution"),
    ({"seeds": [-1]}, "seeds[0]", ">= 0"),
    ({"timing": {"min_repeats": 10 ** 7}}, "timing.min_repeats", "<= 1,000,000"),
    ({"timing": {"budget_s": 1e9}}, "timing.budget_s", "<= 3600"),
    ({"timing": {"warmup": 10 ** 7}}, "timing.warmup", "<= 1,000,000"),
    ({"timing": {"min_sample_s": 1e9}}, "timing.min_sample_s", "<= 3600"),
    ({"eta": [1e200], "kappa": 1e200}, "eta[0]", "overflows"),
    ({"eta": [5e-324]}, "eta[0]", "underflows"),
    ({"layout": "graded", "ratio": 1e300}, "dx.start", "beyond float64"),
    ({"layout": "pinched", "domain": [0.0, 0.2]}, "dx.start", "at least 3 intervals"),
    ({"layout": "jittered", "jitter": [0.1 + 1e-7 * k for k in range(100_001)]}, "layout",
     "100,000"),
])
def test_every_size_is_capped_at_its_key(settings, key, allowed):
    doc = copy.deepcopy(FULL)
    doc["scenes"][0].update(settings)
    err = _error(doc)
    assert err.key == f"scenes[0].{key}" and allowed in err.message, str(err)


@pytest.mark.parametrize("key,value,allowed", [
    ("jobs", 10 ** 6, "<= 4,096"), ("threads_per_worker", 10 ** 6, "<= 4,096"),
    ("retries", 10 ** 6, "<= 100"),
])
def test_the_run_table_is_capped(key, value, allowed):
    doc = copy.deepcopy(FULL)
    doc["run"] = {key: value}
    err = _error(doc)
    assert err.key == f"run.{key}" and allowed in err.message, str(err)


def test_the_cases_of_a_study_are_capped_before_they_are_built():
    from sphconv.limits import MAX_ROWS

    doc = copy.deepcopy(FULL)
    scene = doc["scenes"][0]
    scene["eta"] = [1.0 + k for k in range(1000)]   # 1000 x 2 methods x 2 dx = 4000 rows
    doc["scenes"] = [dict(scene, name=f"s{i}") for i in range(MAX_ROWS // 4000 + 1)]
    err = _error(doc)
    assert err.key == f"scenes[{MAX_ROWS // 4000}]" and f"{MAX_ROWS:,}" in err.message
    assert parse_study(toml_document(dict(doc, scenes=doc["scenes"][:-1])))  # one fewer fits


def test_a_study_file_too_large_is_refused_unread(tmp_path):
    from sphconv.limits import MAX_STUDY_BYTES

    big = tmp_path / "big.toml"
    big.write_text(GOOD + "#" * MAX_STUDY_BYTES)
    with pytest.raises(ConfigError, match="MAX_STUDY_BYTES"):
        load_study(big)
