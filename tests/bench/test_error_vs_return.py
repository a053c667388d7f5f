"""benchmarks/error_vs_return.py: Spearman's ρ with ties, and which diagnostics files it reads."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "error_vs_return", Path(__file__).resolve().parents[2] / "benchmarks" / "error_vs_return.py")
evr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(evr)


def test_spearman_orders_and_ties():
    assert evr.spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert evr.spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # x ranks 0, 1.5, 1.5, 3 (ties share their mean rank), y ranks 0, 1, 2, 3: the centred
    # ranks give a covariance sum of 4.5 and square sums of 4.5 and 5
    assert evr.ranks([5, 7, 7, 9]).tolist() == [0, 1.5, 1.5, 3]
    assert evr.spearman([5, 7, 7, 9], [1, 2, 3, 4]) == pytest.approx(4.5 / (4.5 * 5.0) ** 0.5)


def _rec(label, seed, task, ret, **m):
    return {"label": label, "seed": seed, "task": task, "final_return": ret, **m}


def test_records_keep_their_bags_and_merge_a_trial_diagnosed_twice(tmp_path):
    (tmp_path / "replay-diagnostics-cheetah-vel-m.json").write_text(json.dumps(
        [_rec("SS-RL", 0, 0, -1.0, mse_data=0.1, trunk_drift=None)]))
    (tmp_path / "replay-diagnostics-cheetah-vel-m-lambda.json").write_text(json.dumps(
        [_rec("SS-RL", 0, 0, -1.0, trunk_drift=1.2), _rec("SS-RL, λ_r = 0.3", 0, 0, -2.0, mse_data=0.2)]))
    (tmp_path / "replay-diagnostics-cheetah-vel-mr.json").write_text(json.dumps(
        [_rec("SS-RL", 0, 0, -9.0, mse_data=0.9)]))
    recs = evr.records(tmp_path, "cheetah-vel/m")
    assert set(recs) == {("SS-RL", 0, 0), ("SS-RL, λ_r = 0.3", 0, 0)}
    assert recs[("SS-RL", 0, 0)]["mse_data"] == 0.1 and recs[("SS-RL", 0, 0)]["trunk_drift"] == 1.2


def test_floors_count_each_seed_once_and_read_the_data(tmp_path):
    from ssrl_core.bag import load_task_folder
    from tests.learner.synthetic import write_task_folder

    bags = write_task_folder(tmp_path / "cheetah-vel" / "m", n_tasks=2, episodes=3, length=20)
    f = {"zero_action": -5.0, "uniform_random": -9.0}
    recs = {("SS-RL", 0, 0): _rec("SS-RL", 0, 0, -1.0, teacher_return=10.0, **f),
            ("EWC", 0, 0): _rec("EWC", 0, 0, -3.0, teacher_return=10.0, **f),
            ("SS-RL", 1, 0): _rec("SS-RL", 1, 0, -2.0, teacher_return=20.0, **f)}
    line = evr.head_floors(recs, bags).splitlines()[2]
    data_mean = load_task_folder(bags)[1][0].whole_episode_returns().mean()
    assert line == f"| 0 | -3.0, -2.0, -1.0 | *15.0* | *-5.0* | *-9.0* | *{data_mean:.1f}* |"
