"""Bad input at the command line: a clear message, exit code 2, no traceback, nothing lost."""
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from sphconv.cli.main import main

SMOKE = "configs/smoke.toml"


def _invoke(*args):
    return CliRunner().invoke(main, list(args))


def test_study_too_large_for_memory_is_refused_with_the_estimate(tmp_path):
    cfg = tmp_path / "huge.toml"
    # 2e9 particles at 112 bytes each: 224 GB, far beyond any test machine, and within
    # the 2^31 intervals a case may have (sphconv.limits.MAX_INTERVALS).
    cfg.write_text(Path(SMOKE).read_text().replace(
        "dx = [0.1, 0.05, 0.025]", "dx = [1e-9]"))
    res = _invoke("run", str(cfg), "--out", str(tmp_path / "o"))
    assert res.exit_code == 2, res.output
    assert "particles" in res.output and "GiB" in res.output and "--allow-large" in res.output
    assert "Traceback" not in res.output


def test_output_path_that_is_a_file_is_refused(tmp_path):
    # Root ignores permission bits, so the unwritable folder is simulated by a path whose
    # parent is a regular file: creating it fails for every user.
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    res = _invoke("run", SMOKE, "--out", str(blocker / "out"))
    assert res.exit_code == 2, res.output
    assert "cannot write to the output folder" in res.output
    res = _invoke("run", SMOKE, "--out", str(blocker))
    assert res.exit_code == 2 and "is a file" in res.output  # click's own check of --out


def test_results_folder_of_an_incompatible_version_is_refused(tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"format_version": 0}))
    res = _invoke("run", SMOKE, "--out", str(out))
    assert res.exit_code == 2, res.output
    assert "incompatible sphconv format" in res.output
    assert json.loads((out / "manifest.json").read_text()) == {"format_version": 0}  # untouched


def test_corrupt_table_is_reported_by_plot_and_check_and_rewritten_by_run(tmp_path):
    out = tmp_path / "c"
    assert _invoke("run", SMOKE, "--out", str(out), "-q").exit_code == 0
    (out / "cases.parquet").write_bytes(b"PAR1 torn")
    for cmd in ("plot", "check"):
        res = _invoke(cmd, str(out))
        assert res.exit_code == 2, (cmd, res.output)
        assert "unreadable" in res.output or "cases.parquet" in res.output
        assert "Traceback" not in res.output
    res = _invoke("run", SMOKE, "--out", str(out), "-q")  # every case from the cache
    assert res.exit_code == 0
    assert _invoke("check", str(out)).exit_code == 0


# ------------------------------------------------------------------ absurd sizes (issue 12)


@pytest.mark.parametrize("settings,key", __import__("test_config_fuzz").ABSURD,
                         ids=lambda v: v if isinstance(v, str) else None)
def test_absurd_sizes_exit_2_naming_the_key(settings, key, tmp_path):
    """Every absurd size of the loader fuzz, through the command line: exit 2 at once,
    the key to change named, no traceback, nothing written."""
    import copy

    from test_config_fuzz import BASE
    from toml_text import toml_document

    doc = copy.deepcopy(BASE)
    doc["scenes"][0].update(settings)
    cfg = tmp_path / "absurd.toml"
    cfg.write_text(toml_document(doc))
    res = _invoke("run", str(cfg), "--out", str(tmp_path / "o"))
    assert res.exit_code == 2, res.output
    assert f"absurd.toml: {key}: " in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists()


def test_a_table_where_a_list_belongs_is_named_through_the_command_line(tmp_path):
    cfg = tmp_path / "t.toml"
    cfg.write_text(Path(SMOKE).read_text().replace('methods = ["rk1", "rk2"]',
                                                   'methods = { rk1 = true }'))
    res = _invoke("run", str(cfg), "--dry-run")
    assert res.exit_code == 2, res.output
    assert "scenes[1].methods: expected a list of method names; got a table" in res.output
