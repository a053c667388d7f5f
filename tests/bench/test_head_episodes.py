"""benchmarks/head_episodes.py's report: means over seeds, the seed rule of its test, the episode-level test."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "head_episodes", Path(__file__).resolve().parents[2] / "benchmarks" / "head_episodes.py")
he = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(he)


def _line(label, seed, head, returns, learner=0.0):
    s = he.summarise([(r, 1000, False) for r in returns])
    return {"label": label, "seed": seed, "head": head, "learner_return": learner, "eval_episodes": 5,
            "head_mean": s["mean"], "head_se": s["se"], "head_falls": s["falls"], "head_returns": s["returns"], "teacher_mean": 0.0, "teacher_se": 0.0,
            "teacher_falls": 0}


def test_summarise_counts_falls_and_gives_the_standard_error_of_the_mean():
    s = he.summarise([(1.0, 10, True), (3.0, 1000, False), (5.0, 4, True)])
    assert s["mean"] == 3.0 and s["falls"] == 2
    assert s["se"] == pytest.approx(2.0 / math.sqrt(3))


def test_welch_needs_three_values_a_side_unless_told():
    assert he.welch([1.0, 2.0], [3.0, 4.0]) is None
    assert he.welch([1.0, 2.0], [3.0, 4.0], least=2) == pytest.approx(-2.0 / math.sqrt(0.5))
    assert he.welch([1.0, 1.0, 1.0], [1.0, 1.0, 1.0]) == 0.0  # as the tables: exact on both sides, no difference


def test_the_report_tests_a_head_over_seeds_only_with_three_seeds_a_side():
    rows = ["A", "B"]
    three = [_line("A", s, 0, [10.0 + s, 12.0 + s]) for s in range(3)] + [_line("B", s, 0, [0.0 + s, 2.0 + s]) for s in range(3)]
    line = [ln for ln in he.render(three, rows, 2).splitlines() if ln.startswith("| 0 | ")][0]
    assert line.startswith("| 0 | 12.0 (0.0), 3 seeds | 2.0 (0.0), 3 seeds |")
    assert line.endswith(f"| {he.welch([1.0, 2.0, 3.0], [11.0, 12.0, 13.0]):+.2f} |")  # B minus A
    two = [ln for ln in he.render(three[1:], rows, 2).splitlines() if ln.startswith("| 0 | ")][0]
    assert two.endswith("| – |")


def test_the_seed_by_seed_test_pairs_the_same_seed_and_head_only():
    out = [_line("A", 0, 0, [10.0, 12.0, 14.0]), _line("B", 0, 0, [0.0, 2.0, 4.0]), _line("B", 1, 0, [5.0, 6.0])]
    report = he.render(out, ["A", "B"], 3)
    paired = [ln for ln in report.splitlines() if ln.startswith("| 0 | 0 | ")]
    assert paired == [f"| 0 | 0 | -10.0 | {he.welch([0.0, 2.0, 4.0], [10.0, 12.0, 14.0], least=2):+.2f} |"]  # B minus A
    assert not [ln for ln in report.splitlines() if ln.startswith("| 1 | 0 | ")]


def test_per_trial_per_is_the_mean_of_its_heads_with_both_standard_errors():
    a = [_line("A", 0, h, [100.0 * h, 100.0 * h + 20.0], learner=10.0 * h) for h in range(2)]
    line = [ln for ln in he.render(a, ["A"], 2).splitlines() if ln.startswith("| A | 0 | ")][-1]
    se_head = 20.0 / math.sqrt(2) / math.sqrt(2)  # std of [x, x + 20] over sqrt(2) episodes
    std = se_head * math.sqrt(2)
    assert line == (f"| A | 0 | 5.0 | 60.0 ± {math.sqrt(2 * se_head ** 2) / 2:.1f} | "
                    f"{math.sqrt(2 * std ** 2 / 5) / 2:.1f} |")


def test_the_per_row_table_tests_each_row_against_the_first_over_seeds():
    out = [_line(label, s, h, [base + s + h, base + s + h + 2.0], learner=base)
           for label, base in (("A", 100.0), ("B", 0.0)) for s in range(3) for h in range(2)]
    line = [ln for ln in he.render(out, ["A", "B", "C"], 2).splitlines() if ln.startswith("| B | 3 | ")][0]
    new_a, new_b = [101.5, 102.5, 103.5], [1.5, 2.5, 3.5]  # per seed: the mean over heads of each head's mean
    assert line == f"| B | 3 | 0.0 ± 0.0 | 2.5 ± 1.0 | -inf | {he.welch(new_b, new_a):+.2f} |"  # learner: exact both sides
    assert "C" not in he.render(out, ["A", "B", "C"], 2).split("\n\n")[1]  # a row with no trial gets no column


def test_the_per_row_table_sets_the_rows_beside_the_teachers_and_the_floors():
    out = [{**_line("A", s, h, [100.0, 102.0]), "teacher_mean": 200.0 + s} for s in range(3) for h in range(2)]
    report = he.render(out, ["A"], 2, {"zero action": [50.0, 50.0, 50.0], "data, mean episode": [10.0]})
    lines = report.splitlines()
    t = he.welch([200.0, 201.0, 202.0], [101.0, 101.0, 101.0])  # the ceiling against the first row's new-episode PER
    assert f"| *teachers μ_i on the new episodes (ceiling)* | 3 | | 201.0 ± 1.0 | | {t:+.2f} |" in lines
    assert "| *zero action (the learner's episodes)* | 3 | 50.0 ± 0.0 | | +inf | |" in lines  # exact both sides, as the tables
    assert "| *data, mean episode (the learner's episodes)* | 1 | 10.0 | | +inf | |" in lines  # a constant takes part


def test_a_report_of_pi_after_task_k_says_so_and_the_final_one_does_not():
    final = [_line("A", 0, h, [1.0, 2.0]) for h in range(2)]
    assert not he.render(final, ["A"], 2).startswith("π as it was")
    after = [{**line, "after_task": 1} for line in final]
    assert he.render(after, ["A"], 2).startswith("π as it was at the end of task 1, not the final π")


def test_bwt_from_the_new_episodes_reads_the_diagonal_from_pi_after_each_task():
    out = []
    for label, drop in (("A", 10.0), ("B", 0.0)):
        for s in range(3):
            out.append({**_line(label, s, 0, [100.0 + drop + s, 100.0 + drop + s], learner=500.0), "after_task": 0})
            out += [{**_line(label, s, h, [100.0 + s, 100.0 + s], learner=100.0), "after_task": None} for h in range(2)]
    out.append({**_line("C", 0, 0, [1.0, 1.0]), "after_task": None})  # no π after task 0: no BWT
    out += [{**_line("D", s, h, [1.0, 1.0]), "after_task": k} for s in range(3) for k in range(2)
            for h in range(k + 1)]  # π after tasks 0 and 1 but no final π: no BWT
    report = he.render_bwt(out, ["A", "B", "C", "D"], 2)
    lines = report.splitlines()
    a = [ln for ln in lines if ln.startswith("| A | 3 | ")][0]
    assert a.startswith("| A | 3 | 400.0 ± 0.0 | 10.0 ± 0.0 |")  # learner: 500 − 100; new: (110 + s) − (100 + s)
    b = [ln for ln in lines if ln.startswith("| B | 3 | ")][0]
    assert b.startswith("| B | 3 | 400.0 ± 0.0 | 0.0 ± 0.0 | +0.00 | -inf |")
    assert not [ln for ln in lines if ln.startswith(("| C |", "| D |"))]
    assert he.render_bwt([ln for ln in out if ln["after_task"] is None], ["A"], 2) == ""


def test_bwt_by_old_head_splits_the_row_mean_into_each_heads_loss():
    out = []
    for label, drops in (("A", (30.0, 0.0)), ("B", (0.0, 12.0))):
        for s in range(3):
            for k, drop in enumerate(drops):  # π after task k: head k scores 100 + drop, later heads are not rolled out
                out += [{**_line(label, s, h, [100.0 + (drop if h == k else 0.0)] * 2, learner=100.0), "after_task": k}
                        for h in range(k + 1)]
            out += [{**_line(label, s, h, [100.0, 100.0], learner=100.0), "after_task": None} for h in range(3)]
    report = he.render_bwt(out, ["A", "B"], 2)
    lines = report.splitlines()
    assert "| A | 30.0 (0.0) | 0.0 (0.0) |  |  |" in lines  # head 0 lost 30, head 1 nothing; the first row has no t
    b = [ln for ln in lines if ln.startswith("| B | 0.0 (0.0) | 12.0 (0.0) |")][0]
    assert b.endswith("| -inf | +inf |")  # no spread over seeds: the differences are exact
    assert "| A | 1 | 0.0 → 30.0 | 0.0 → 0.0 |" in lines
    assert [ln for ln in lines if ln.startswith("| A | 3 | ")][0].startswith("| A | 3 | 0.0 ± 0.0 | 15.0 ± 0.0 |")


def test_from_json_reports_only_the_rows_asked_for(tmp_path, monkeypatch):
    """Runs' JSON files that also hold other rows (a file of every row beside one of a few) merge into a report
    of --rows alone."""
    final = [{**_line(label, s, h, [100.0 + s, 101.0 + s]), "after_task": None, "episodes": 2, "first_reset_seed": 100 + s}
             for label in ("A", "B") for s in range(3) for h in range(2)]
    (tmp_path / "both.json").write_text(json.dumps(final))
    (tmp_path / "results").mkdir()
    monkeypatch.setattr(sys, "argv", ["head_episodes.py", "--rows", "A", "--results", str(tmp_path / "results"),
                                      "--from-json", str(tmp_path / "both.json"), "--out", str(tmp_path), "--name", "r"])
    he.main()
    report = (tmp_path / "r.md").read_text()
    assert "| A | 0 | 0 |" in report and "| B |" not in report
