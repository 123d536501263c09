"""The Fig. 7 comparison's aggregation and table (the training runs themselves are the pipeline's)."""

import pytest

from tric.reports.compare import SETS, aggregate, markdown


def _rows():
    rows = []
    for label, _ in SETS:
        rows.append({"method": "teacher", "seed": None, "set": label, "grasp_error_mean": 0.1, "grasp_error_std": 0.01,
                     "success_rate": 1.0, "collision_free_rate": 1.0})
        for seed, err in enumerate((0.2, 0.4, 0.6)):
            rows.append({"method": "TRIC K=30", "seed": seed, "set": label, "grasp_error_mean": err,
                         "grasp_error_std": 0.0, "success_rate": 1.0 - err, "collision_free_rate": 1.0})
    return rows


def test_aggregate_mean_and_spread_over_seeds():
    table = aggregate(_rows())
    tric = [r for r in table if r["method"] == "TRIC K=30"]
    assert len(tric) == 3 and all(r["runs"] == 3 for r in tric)
    assert tric[0]["grasp_error_mean"] == pytest.approx(0.4)
    assert tric[0]["grasp_error_std"] == pytest.approx((((0.2 - 0.4) ** 2 + 0 + (0.6 - 0.4) ** 2) / 3) ** 0.5)
    assert tric[0]["success_rate"] == pytest.approx(0.6)
    teacher = [r for r in table if r["method"] == "teacher"]
    assert teacher[0]["runs"] == 1 and teacher[0]["grasp_error_std"] == 0.01  # one run: the spread over scenes


def test_markdown_has_one_row_per_method_and_a_column_per_set():
    text = markdown(aggregate(_rows()))
    lines = [ln for ln in text.splitlines() if ln.startswith("| ")]
    assert lines[0] == "| method | " + " | ".join(s for s, _ in SETS) + " |"
    assert [ln.split(" | ")[0] for ln in lines[1:]] == ["| teacher", "| TRIC K=30"]
    assert "0.400 +- 0.163" in text
