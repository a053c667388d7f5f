"""The SAC collector at smoke scale: both qualities written, medium threshold recorded, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ssrl_core.bag import iter_transitions, read_info, read_transitions
from ssrl_core.collect import CollectConfig, bag_path, collect
from ssrl_core.tasks import TaskSequence


@pytest.mark.slow
def test_collect_smoke_writes_mr_and_m_and_resumes(tmp_path):
    cfg = CollectConfig.for_scale("smoke", n_tasks=2)
    records = collect(cfg, tmp_path, jobs=1, only=(1,))
    assert [r["task"] for r in records] == ["cheetah-vel-1"]
    mr, m = bag_path(tmp_path, "cheetah-vel", "mr", 1), bag_path(tmp_path, "cheetah-vel", "m", 1)
    assert not bag_path(tmp_path, "cheetah-vel", "mr", 0).exists()
    arrays, info = read_transitions(mr)
    assert len(arrays) == records[0]["sac_steps"] <= cfg.max_steps
    assert set(arrays.task.tolist()) == {1}
    # Episodes are whole and follow each other; truncation at the configured horizon.
    assert arrays.step.max() == cfg.max_episode_steps - 1 and arrays.truncated.sum() == len(arrays) // cfg.max_episode_steps
    assert np.array_equal(arrays.obs[1:100], arrays.next_obs[:99]), "s' of a step is s of the next"
    thr = float(info.dataset["medium_threshold"])
    rnd, exp = float(info.dataset["random_return"]), float(info.dataset["expert_return"])
    assert thr == pytest.approx(rnd + (exp - rnd) / 3)
    assert json.loads(info.dataset["task"])["index"] == 1 and info.dataset["quality"] == "mr"
    assert info.summary["medium_reached"] in ("true", "false")
    assert len(list(iter_transitions(m))) == cfg.m_transitions and read_info(m).dataset["quality"] == "m"
    seq = TaskSequence.load(tmp_path / "cheetah-vel" / "sequence.json")
    assert seq.tasks[1].params == json.loads(info.dataset["task"])["params"]

    before = mr.stat().st_mtime_ns
    assert collect(cfg, tmp_path, jobs=1, only=(1,)) == [], "a complete task is not collected again"
    assert mr.stat().st_mtime_ns == before
    with pytest.raises(ValueError, match="other settings"):
        collect(CollectConfig.for_scale("smoke", n_tasks=2, m_transitions=150), tmp_path, jobs=1, only=(1,))


def test_config_validation():
    with pytest.raises(ValueError, match="unknown scale"):
        CollectConfig.for_scale("huge")
    with pytest.raises(ValueError, match="max_steps"):
        CollectConfig.for_scale("smoke", max_steps=0).validate()
    with pytest.raises(ValueError, match="unknown task family"):
        CollectConfig.for_scale("smoke", family="hopper").validate()
