"""benchmarks/evaluation_noise.py: the standard errors a trial's own evaluation episodes leave in PER and BWT."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ssrl_core.config import LearnConfig

_spec = importlib.util.spec_from_file_location(
    "evaluation_noise", Path(__file__).resolve().parents[2] / "benchmarks" / "evaluation_noise.py")
en = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(en)


def _record(episodes, label="A", seed=0):
    """A result file of two tasks whose matrix and PER/BWT follow from ``episodes`` (Eq. 14)."""
    matrix = [[None if e is None else float(np.mean(e)) for e in row] for row in episodes]
    config = LearnConfig.for_scale("smoke", "ant-dir", seed=seed).to_dict()
    return {"label": label, "config": config, "bags": "ant-dir/mr", "matrix": matrix, "episodes": episodes,
            "PER": float(np.mean(matrix[-1])), "BWT": matrix[0][0] - matrix[1][0],
            "teachers": {"ant-dir-0": {"return": 7.0}, "ant-dir-1": {"return": 9.0}}}


def test_per_standard_error_pools_the_heads_as_independent():
    t = en.trial_noise(_record([[[1.0, 2.0, 3.0], None], [[0.0, 0.0, 0.0], [10.0, 20.0, 30.0]]]))
    # head 0 final: variance 0; head 1: variance 100 over 3 episodes -> sqrt(100/3) / 2 heads
    assert t["PER_se"] == pytest.approx(math.sqrt(100 / 3) / 2)
    assert t["PER"] == pytest.approx(10.0) and t["episodes"] == 3


def test_bwt_standard_error_is_paired_by_episode():
    # head 0 keeps each episode's return exactly: its loss is 0 on every episode, though the episodes vary
    kept = en.trial_noise(_record([[[100.0, 900.0, 400.0], None], [[100.0, 900.0, 400.0], [5.0, 6.0, 7.0]]]))
    assert kept["BWT"] == 0.0 and kept["BWT_se"] == 0.0
    # unpaired, the same returns would give a standard error of about 231; paired, losses 90, 110, 100
    lost = en.trial_noise(_record([[[100.0, 900.0, 400.0], None], [[10.0, 790.0, 300.0], [5.0, 6.0, 7.0]]]))
    assert lost["BWT"] == pytest.approx(100.0)
    assert lost["BWT_se"] == pytest.approx(np.std([90.0, 110.0, 100.0], ddof=1) / math.sqrt(3))


def test_a_file_without_episodes_is_not_scored():
    rec = _record([[[1.0, 2.0], None], [[1.0, 2.0], [3.0, 4.0]]])
    rec["episodes"] = None
    assert en.trial_noise(rec) is None


def test_row_noise_gives_the_evaluation_share_and_the_smallest_resolvable_difference():
    trials = [{"PER": v, "PER_se": se} for v, se in ((0.0, 3.0), (10.0, 4.0), (20.0, 12.0))]
    r = en.row_noise(trials, "PER")
    rms = math.sqrt((9 + 16 + 144) / 3)
    assert r["rms_se"] == pytest.approx(rms)
    assert r["share"] == pytest.approx(rms ** 2 / 100.0)  # std of 0, 10, 20 is 10
    assert r["resolvable"] == pytest.approx(2 * math.sqrt(2 / 3) * rms)
    assert en.row_noise([{"BWT": None, "BWT_se": None}], "BWT") is None  # Multitask has no BWT


def test_report_names_the_files_left_out_and_shows_the_floors(tmp_path, monkeypatch, capsys):
    (tmp_path / "000000000000000a.json").write_text(json.dumps(_record([[[1.0, 3.0], None], [[1.0, 3.0], [2.0, 6.0]]])))
    old = _record([[[1.0, 3.0], None], [[1.0, 3.0], [2.0, 6.0]]], label="B", seed=1)
    old["episodes"] = None
    (tmp_path / "000000000000000b.json").write_text(json.dumps(old))
    monkeypatch.setattr(sys, "argv", ["evaluation_noise.py", "--results", str(tmp_path), "--out", str(tmp_path / "r.md")])
    asked = []
    monkeypatch.setattr(en, "floors", lambda bags, seeds, *a: asked.append((bags, seeds)) or {"zero action": [-5.0]})
    en.main()
    report = (tmp_path / "r.md").read_text()
    assert asked == [("bags/ant-dir/mr", [0, 1])]  # the floors of every seed of the folder's files
    assert "| *teachers μ_i on their own tasks (ceiling)* | 2 | 8.0 ± 0.0 |" in report  # a set per seed, each mean 8
    assert "| *zero action* | 1 | -5.0 |" in report
    assert "| A | 0 | 3.0 | 1.1 | 0.0 | 0.0 |" in report  # head 1: sd 2.83 over 2 episodes, /2 heads
    assert "B seed 1 (`000000000000000b.json`)" in report


def test_a_file_that_is_not_a_result_names_itself(tmp_path, monkeypatch):
    (tmp_path / "replay-diagnostics-ant-dir-mr.json").write_text("[]")  # a report beside the trials: not read
    (tmp_path / "00000000000000ba.json").write_text("{not json")
    monkeypatch.setattr(sys, "argv", ["evaluation_noise.py", "--results", str(tmp_path)])
    with pytest.raises(SystemExit, match="00000000000000ba.json: not a trial result file"):
        en.main()
