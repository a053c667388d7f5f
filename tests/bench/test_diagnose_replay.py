"""benchmarks/diagnose_replay.py's report: the per-task-end own-path table and its ratio column."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "diagnose_replay", Path(__file__).resolve().parents[2] / "benchmarks" / "diagnose_replay.py")
dr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dr)


def _line(by_task):
    return {"label": "SS-RL", "seed": 0, "task": 1, "final_return": 10.0, "replayed_return": 10.0, "falls": 0,
            "teacher_falls": 0, "episodes": 5, "mean_steps": 100.0, "teacher_steps": 100.0, "teacher_return": 20.0,
            "zero_action": 1.0, "uniform_random": 0.0, "mse_buffer": 0.01, "mse_data": 0.04,
            # JSON keys are strings: the report orders them as task numbers (10 after 2)
            "mse_data_by_task": {"1": 0.002, "2": 0.03, "10": 0.04},
            "mse_teacher_path": 0.02, "mse_own_path": 0.05, "coverage": 1.0, "buffer_states": 10,
            "trunk_drift": 0.1, "head_drift": 0.2, "own_path_by_task": by_task}


def test_own_path_by_task_table_orders_task_ends_and_divides_at_the_heads_own_task():
    report = dr.render([_line({"10": [5.0, 0.09], "1": [30.0, 0.02], "2": [20.0, 0.05]})], ["SS-RL"])
    row = [ln for ln in report.splitlines() if ln.startswith("| SS-RL | 0 | 1 | 30.0")]
    assert row == ["| SS-RL | 0 | 1 | 30.0, 20.0, 5.0 | 0.0200, 0.0500, 0.0900 | 0.0020, 0.0300, 0.0400 | 10.0 |"]


def test_the_main_table_orders_task_ends_as_numbers():
    row = [ln for ln in dr.render([_line(None)], ["SS-RL"]).splitlines() if ln.startswith("| SS-RL | 0 | 1 |")]
    assert len(row) == 1 and "| 0.002, 0.030, 0.040 |" in row[0]


def test_without_paths_by_task_the_report_has_no_such_table():
    assert "own path ÷ D_j" not in dr.render([_line(None)], ["SS-RL"])


def test_path_distances_split_the_buffer_into_data_and_model_states():
    import numpy as np

    data = np.array([[0.0, 0.0], [10.0, 0.0]], dtype=np.float32)
    buffer = np.array([[0.0, 0.0], [10.0, 0.0], [1.0, 1.0]], dtype=np.float32)  # two dataset states, one model state
    path = np.array([[1.0, 0.0], [1.0, 2.0]], dtype=np.float32)
    d = dr.path_distances(path, buffer, data)
    assert d["path_to_data_states"] == pytest.approx((1.0 + 5 ** 0.5) / 2)
    assert d["path_to_model_states"] == pytest.approx(1.0)
    # a buffer of dataset states only (SS-RL's), or no buffer: nothing to compare
    assert dr.path_distances(path, buffer[:2], data) == {"path_to_data_states": None, "path_to_model_states": None}
    assert dr.path_distances(path, None, data)["path_to_model_states"] is None


def test_the_report_gives_the_path_distances_only_for_rows_whose_buffers_hold_model_states():
    line = {**_line(None), "path_to_data_states": 2.0, "path_to_model_states": 0.5}
    assert "| SS-RL | 2.000 | 0.500 |" in dr.render([line], ["SS-RL"]).splitlines()
    assert "model) states" not in dr.render([_line(None)], ["SS-RL"])


def test_the_per_task_summary_averages_each_old_head_over_the_rows_seeds_only():
    lines = [{**_line(None), "seed": 0, "final_return": 10.0, "teacher_return": 20.0, "mse_data": 0.04},
             {**_line(None), "seed": 1, "final_return": 30.0, "teacher_return": 40.0, "mse_data": 0.08},
             {**_line(None), "seed": 0, "task": 2, "final_return": -5.0, "mse_buffer": None, "coverage": None},
             {**_line(None), "label": "Vanilla ER", "final_return": 99.0}]
    report = dr.render(lines, ["SS-RL", "Vanilla ER"]).splitlines()
    assert "| SS-RL | 1 | 2 | 20.0 | 30.0 | *1.0* | 0.0100 | 0.0600 | 0.0200 | 0.0500 | 1.00 | 0.100 |" in report
    # a row without a buffer shows none, and another row's head is not pooled in
    assert "| SS-RL | 2 | 1 | -5.0 | 20.0 | *1.0* | – | 0.0400 | 0.0200 | 0.0500 | – | 0.100 |" in report
    assert "| Vanilla ER | 1 | 1 | 99.0 | 20.0 | *1.0* | 0.0100 | 0.0400 | 0.0200 | 0.0500 | 1.00 | 0.100 |" in report


def test_rerender_without_rows_keeps_every_row_of_the_saved_report():
    lines = [dict(_line([]), label="EWC"), _line([]), dict(_line([]), label="EWC", seed=1)]
    md = dr.rerender(lines, None)
    assert md == dr.render(lines, ["EWC", "SS-RL"])
    assert "| EWC | 1 | 1 |" in md and "| SS-RL | 0 | 1 |" in md
    # the row summaries follow the rows asked for: naming only EWC drops SS-RL's
    assert dr.rerender(lines, ["EWC"]).count("| SS-RL |") < md.count("| SS-RL |")


def test_a_run_lists_its_lines_in_row_order_so_rerender_gives_back_its_markdown():
    recs = [{"label": lab, "config": {"seed": seed}} for lab, seed in (("EWC", 1), ("SS-RL", 1), ("EWC", 0), ("SS-RL", 0))]
    ordered = dr.in_row_order(recs, ["SS-RL", "EWC"])
    assert [(r["label"], r["config"]["seed"]) for r in ordered] == [("SS-RL", 0), ("SS-RL", 1), ("EWC", 0), ("EWC", 1)]
    lines = [{**_line(None), "label": r["label"], "seed": r["config"]["seed"]} for r in ordered]
    assert dr.rerender(lines, None) == dr.render(lines, ["SS-RL", "EWC"])
