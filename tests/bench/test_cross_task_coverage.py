"""benchmarks/cross_task_coverage.py: which candidate set lies nearer an earlier task's data."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from ssrl_core.data import TransitionArrays

_spec = importlib.util.spec_from_file_location(
    "cross_task_coverage", Path(__file__).resolve().parents[2] / "benchmarks" / "cross_task_coverage.py")
ctc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ctc)


def _data(obs: np.ndarray, episode_len: int = 10) -> TransitionArrays:
    n = len(obs)
    return TransitionArrays(obs=obs.astype(np.float32), actions=np.zeros((n, 2), np.float32), rewards=np.zeros(n, np.float32),
                            next_obs=obs.astype(np.float32), terminated=np.zeros(n, bool), truncated=np.zeros(n, bool),
                            task=np.zeros(n, np.int64), episode=np.arange(n) // episode_len, step=np.arange(n) % episode_len)


def test_a_later_task_on_the_same_states_is_nearer_and_a_shifted_one_is_farther():
    rng = np.random.default_rng(0)
    d0 = rng.normal(size=(400, 3))
    same, shifted = _data(d0.copy()), _data(d0 + 10.0)
    near = ctc.coverage([_data(d0), same], buffer=2, segment=10, samples=200, draws=2, seed=0)
    far = ctc.coverage([_data(d0), shifted], buffer=2, segment=10, samples=200, draws=2, seed=0)
    assert len(near) == 1 and near[0]["next"] < 1e-3 < near[0]["buffer"]  # the same states cover D_0 exactly
    assert far[0]["next"] > far[0]["buffer"] > 0.0
    assert near[0]["buffer"] == far[0]["buffer"]  # the buffer is D_0's own, whatever comes after
    assert near[0]["states"] == {"D_j": 400, "probe": 200, "buffer": 20, "next": 400, "later": 400}
    assert "| x | 0 |" in ctc.render({"x": far}, {"samples": 200, "buffer": 2, "segment": 10, "draws": 2}) \
        and "neither" in ctc.render({"x": far}, {"samples": 200, "buffer": 2, "segment": 10, "draws": 2})


def test_later_takes_every_later_task():
    rng = np.random.default_rng(1)
    d0 = rng.normal(size=(300, 3))
    recs = ctc.coverage([_data(d0), _data(d0 + 10.0), _data(d0.copy())], buffer=2, segment=10, samples=100, draws=1, seed=0)
    assert [r["task"] for r in recs] == [0, 1]
    assert recs[0]["next"] > recs[0]["buffer"] and recs[0]["later"] < 1e-3  # task 2 repeats task 0's states
