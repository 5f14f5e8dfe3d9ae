"""The README's generated blocks show exactly the committed files in results/ (so a
number in the README cannot drift from the run that produced it), and the README names
the two commands."""
from pathlib import Path

from tools.readme import BLOCKS, CODE_BLOCKS, block, code_block

ROOT = Path(__file__).resolve().parent.parent


def test_generated_blocks_match_results():
    text = (ROOT / "README.md").read_text()
    shown = 0
    for name, rel in BLOCKS.items():
        body = block(text, name)
        if body is None:
            continue
        path = ROOT / rel
        assert path.exists(), f"README block {name!r} shows {rel}, which is not committed"
        assert body == path.read_text().rstrip("\n") + "\n", (
            f"README block {name!r} differs from {rel}: run `python -m tools.readme`")
        shown += 1
    assert shown >= 4  # the paper report, cheapest table, stability matrix, benchmarks


def test_code_generated_blocks_match_the_code():
    """The column reference is generated from sphconv/results/schema.py, the one declaration."""
    text = (ROOT / "README.md").read_text()
    for name in CODE_BLOCKS:
        body = block(text, name)
        assert body is not None, f"README has no generated block {name!r}"
        assert body == code_block(name), f"README block {name!r} is stale: run `python -m tools.readme`"


def test_readme_names_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert "make paper" in text and "make test" in text
