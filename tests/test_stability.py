"""sphconv.analysis.stability.stability_matrix on small hand-made case tables: one row per (scene,
dim) in first-appearance order, the worst status per method with its count."""
import pandas as pd

from sphconv.analysis.stability import stability_matrix


def _rows(text):
    return [line for line in text.splitlines() if line.startswith("| ")]


def test_rows_are_scene_and_dim_pairs_in_first_appearance_order():
    cases = pd.DataFrame({
        "scene": ["corner", "corner", "corner", "ball", "corner", "ball"],
        "dim": [3, 3, 2, 2, 2, 3],
        "method": ["kgc", "rk2", "kgc", "kgc", "rk2", "rk2"],
        "status": ["ok", "singular", "roundoff", "ok", "nonfinite", "ok"],
    })
    rows = _rows(stability_matrix(cases))
    assert rows[0] == "| scene | dim | kgc | rk2 |"
    assert rows[2:] == ["| corner | 3 | ok | singular |", "| corner | 2 | roundoff | nonfinite |",
                        "| ball | 2 | ok | - |", "| ball | 3 | - | ok |"]


def test_a_table_without_dim_is_1d_and_counts_the_worst_status():
    cases = pd.DataFrame({"scene": ["a", "a", "a", "b"], "method": ["kgc"] * 4,
                          "status": ["ok", "singular", "ok", "roundoff"]})
    rows = _rows(stability_matrix(cases))
    assert rows[2:] == ["| a | 1 | singular 1/3 |", "| b | 1 | roundoff |"]
    assert "**nonfinite**" in stability_matrix(cases)  # the legend
