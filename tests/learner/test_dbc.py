"""Dual Behaviour Cloning (Eq. 13): replay keeps an old head, Finetune (λ_r = 0) forgets it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.config import LearnConfig
from ssrl_core.continual import ContinualLearner
from ssrl_core.policy import MultiHeadPolicy
from tests.learner.synthetic import write_task_folder


def _head0_error(run, task: int, buffer_obs: np.ndarray, buffer_act: np.ndarray) -> float:
    ck = load_checkpoint(run / "checkpoints" / f"task{task}-phase3.pt")
    policy = MultiHeadPolicy.from_checkpoint_state(ck["policy"])
    return float(np.mean((policy.numpy_head(0)(buffer_obs) - buffer_act) ** 2))


@pytest.mark.slow
def test_replay_protects_old_head_finetune_does_not(tmp_path):
    bags = write_task_folder(tmp_path / "bags")
    base = LearnConfig.for_scale("smoke", steps=1500, batch_size=128, eval_interval=1500, buffer_size=8, candidates=16)
    errors = {}
    for method in ("ss-rl-no-mbts", "finetune"):
        run = tmp_path / method
        ContinualLearner(bags, run, dataclasses.replace(base, method=method), progress=False).run()
        # B_0 as the replaying run stored it: the yardstick for both methods.
        buf = load_checkpoint(tmp_path / "ss-rl-no-mbts" / "checkpoints" / "task0-phase3.pt")["buffers"]["0"]
        obs, act = buf["obs"].numpy(), buf["actions"].numpy()
        errors[method] = (_head0_error(run, 0, obs, act), _head0_error(run, 1, obs, act))
    (rep0, rep1), (ft0, ft1) = errors["ss-rl-no-mbts"], errors["finetune"]
    assert rep0 < 0.1 and ft0 < 0.1, f"head 0 must learn task 0 first: {errors}"
    assert rep1 < 2 * rep0 + 0.02, f"with replay head 0 stays close to its task-0 error: {errors}"
    assert ft1 > 3 * ft0 and ft1 > 2 * rep1, f"without replay head 0 forgets: {errors}"
