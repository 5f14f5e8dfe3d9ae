"""``sphconv init`` and the example studies shipped with the package (issue 15, item 5).

The templates are package data (sphconv/templates/*.toml, read through
importlib.resources); templates/paper.toml must stay byte-identical to configs/paper.toml
(the single text of the paper's study), and the smoke and 2D templates must stay small
(the wheel check of `make test` runs the smoke one with an empty Numba cache).  Whether
the wheel holds the templates, py.typed and LICENSE, and whether an installed wheel runs
init, run, plot and check outside the checkout, is `make wheel-check` (it needs the
package index to build and install, which a unit test must not).
"""
from __future__ import annotations

import re
import shlex
import sys
from importlib import resources
from pathlib import Path

import pytest
from click.testing import CliRunner
from faults import assert_no_traceback

from sphconv.cli.main import main
from sphconv.cli.init import DEFAULT_TEMPLATE, TEMPLATES, results_folder, template_bytes
from sphconv.config.load import load_study

if sys.version_info >= (3, 11):
    import tomllib
else:                                   # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent


def _shipped() -> dict[str, bytes]:
    """name -> bytes of every *.toml in the package's templates folder (via resources)."""
    folder = resources.files("sphconv").joinpath("templates")
    return {p.name[:-5]: p.read_bytes() for p in folder.iterdir() if p.name.endswith(".toml")}


def _init(tmp_path, monkeypatch, *args):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(main, ["init", *args])
    assert_no_traceback(res)
    return res


def test_registered_names_are_the_shipped_files():
    assert set(_shipped()) == set(TEMPLATES)
    assert DEFAULT_TEMPLATE == "smoke"
    assert "init" in main.commands
    for name, data in _shipped().items():
        assert template_bytes(name) == data
    with pytest.raises(KeyError):
        template_bytes("nope")


def test_paper_template_is_configs_paper():
    """One text of the paper's study: `make paper` and `sphconv init --template paper`
    must run the same file (edit both, or the test fails)."""
    assert template_bytes("paper") == (ROOT / "configs" / "paper.toml").read_bytes()


@pytest.mark.parametrize("name", sorted(TEMPLATES))
def test_every_template_is_a_valid_study(tmp_path, name):
    path = tmp_path / f"{name}.toml"
    path.write_bytes(template_bytes(name))
    study = load_study(path)
    assert study.name == name                # so results/<template name>
    assert study.out is None                 # results go below the working directory
    assert any(s.expect for s in study.scenes)              # something for `check`


def test_small_templates_stay_small(tmp_path):
    """The smoke template is what the wheel check runs with an empty Numba cache: each
    method in 1D is one routine to compile (1 to 3 s each), so at most three; the 2D one
    is meant to run in seconds too."""
    for name, dim in (("smoke", 1), ("2d", 2)):
        path = tmp_path / f"{name}.toml"
        path.write_bytes(template_bytes(name))
        study = load_study(path)
        methods = {m for s in study.scenes for m in s.methods}
        assert {s.dim for s in study.scenes} == {dim}
        assert 2 <= len(methods) <= 3, methods
        n_cases = sum(len(s.dx) * sum(len(s.eta[m]) for m in s.methods) for s in study.scenes)
        assert n_cases <= 24, n_cases
        assert max(len(s.dx) for s in study.scenes) <= 5


def test_init_writes_the_default_template_and_says_what_next(tmp_path, monkeypatch):
    res = _init(tmp_path, monkeypatch)
    assert res.exit_code == 0, res.output
    assert (tmp_path / "smoke.toml").read_bytes() == template_bytes("smoke")
    out = res.stdout
    assert "wrote smoke.toml" in out
    for cmd in ("sphconv run smoke.toml", "sphconv plot results/smoke",
                "sphconv check results/smoke"):
        assert re.search(rf"^\s+{re.escape(cmd)}\s", out, re.M), out


@pytest.mark.parametrize("name", sorted(TEMPLATES))
def test_printed_results_folder_is_where_run_writes(tmp_path, monkeypatch, name):
    """``run`` writes to ``study.out or results/<study name>`` below the working
    directory (sphconv.cli.main.run); the commands init prints must name that folder."""
    res = _init(tmp_path, monkeypatch, "--template", name, "studies/x.toml")  # no folder
    assert res.exit_code == 2 and "studies does not exist" in res.stderr, res.output
    (tmp_path / "studies").mkdir()
    res = _init(tmp_path, monkeypatch, "--template", name, "studies")
    assert res.exit_code == 0, res.output
    written = tmp_path / "studies" / f"{name}.toml"
    assert written.read_bytes() == template_bytes(name)
    study = load_study(written)
    expected = str(Path(study.out or Path("results") / study.name))
    assert results_folder(written.read_text()) == expected
    assert f"sphconv run {shlex.quote(str(Path('studies') / f'{name}.toml'))} " in res.stdout
    assert f"sphconv plot {expected} " in res.stdout
    assert f"sphconv check {expected} " in res.stdout


def test_refuses_to_overwrite_without_force(tmp_path, monkeypatch):
    mine = tmp_path / "mine.toml"
    mine.write_text("my own study\n")
    res = _init(tmp_path, monkeypatch, "mine.toml")
    assert res.exit_code == 2
    assert "mine.toml exists" in res.stderr and "--force" in res.stderr, res.stderr
    assert mine.read_text() == "my own study\n"
    res = _init(tmp_path, monkeypatch, "--force", "--template", "2d", "mine.toml")
    assert res.exit_code == 0, res.output
    assert mine.read_bytes() == template_bytes("2d")
    assert [p.name for p in tmp_path.iterdir()] == ["mine.toml"]     # no temporary left


def test_list_and_help_name_every_template(tmp_path, monkeypatch):
    res = _init(tmp_path, monkeypatch, "--list")
    assert res.exit_code == 0
    lines = res.stdout.splitlines()
    assert [ln.split()[0] for ln in lines] == list(TEMPLATES)
    assert list(tmp_path.iterdir()) == []                           # --list writes nothing
    help_text = _init(tmp_path, monkeypatch, "--help").stdout
    for name, line in TEMPLATES.items():
        assert re.search(rf"^\s+{re.escape(name)}\s+{re.escape(line)}$", help_text, re.M), \
            help_text


@pytest.mark.parametrize("args, message", [
    (["--template", "nope"], "'nope' is not one of"),
    ([""], "DEST is empty"),
])
def test_bad_arguments_are_usage_errors(tmp_path, monkeypatch, args, message):
    res = _init(tmp_path, monkeypatch, *args)
    assert res.exit_code == 2 and message in res.stderr, res.output
    assert list(tmp_path.iterdir()) == []


def test_package_data_declares_the_templates():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "templates/*.toml" in pyproject["tool"]["setuptools"]["package-data"]["sphconv"]


def test_make_test_runs_the_wheel_check():
    """CI runs `make test`; the wheel check must be part of it, after the pytest line."""
    text = (ROOT / "Makefile").read_text()
    recipe = text.split("\ntest: ", 1)[1].split("\n\n", 1)[0].splitlines()
    pytest_at = next(i for i, ln in enumerate(recipe) if "-m pytest" in ln)
    assert any("wheel-check" in ln for ln in recipe[pytest_at + 1:]), recipe
    assert re.search(r"^wheel-check:", text, re.M)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["smoke", "2d"])
def test_template_runs_and_its_claims_hold(tmp_path, monkeypatch, name):
    """init, run (minimum repeats), check from an empty folder: every claim passes."""
    res = _init(tmp_path, monkeypatch, "--template", name)
    assert res.exit_code == 0, res.output
    out = results_folder(template_bytes(name).decode())
    runner = CliRunner()
    res = runner.invoke(main, ["run", f"{name}.toml", "-q", "--budget", "0"])
    assert_no_traceback(res)
    assert res.exit_code == 0, res.output
    assert (tmp_path / out / "cases.parquet").is_file()
    res = runner.invoke(main, ["check", out])
    assert_no_traceback(res)
    assert res.exit_code == 0, res.output
    assert re.search(r"(\d+) claims: \1 pass, 0 fail", res.stdout), res.stdout
