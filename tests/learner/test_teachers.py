"""Shared teachers μ_i and OER's replay targets: B_j holds μ_j(s), every method distils the same μ_i."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from ssrl_core.bag import load_task_folder
from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.config import LearnConfig
from ssrl_core.continual import ContinualLearner, ReplayBatches
from ssrl_core.networks import Normalizer
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.teachers import load_or_train, teacher_key
from tests.learner.synthetic import write_task_folder


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    return write_task_folder(tmp_path_factory.mktemp("bags"), n_tasks=2, episodes=4, length=40)


def _cfg(method: str, **kw) -> LearnConfig:
    return LearnConfig.for_scale("smoke", **{"method": method, "steps": 60, "teacher_steps": 80, "eval_interval": 60, **kw})


def _teacher(cache, bags, cfg: LearnConfig, task: int):
    seq, data = load_task_folder(bags)
    t = load_or_train(cache, data[task], seq[task], cfg)
    return t, data[task]


def test_replay_targets_are_the_teachers_actions(bags, tmp_path):
    cfg = _cfg("ss-rl-no-mbts")
    results = ContinualLearner(bags, tmp_path / "run", cfg, progress=False, teacher_cache=tmp_path / "teachers").run()
    task1 = [p for p in results["diagnostics"] if p["step"] > cfg.steps]
    assert task1 and all(p["buffer_mse_0"] >= 0 and p["trunk_drift"] > 0 for p in task1), "forgetting diagnostics of task 1"
    buf = load_checkpoint(tmp_path / "run" / "checkpoints" / "task0-phase3.pt")["buffers"]["0"]
    obs, targets = buf["obs"].numpy(), buf["actions"].numpy()
    teacher, data = _teacher(tmp_path / "teachers", bags, cfg, 0)
    assert np.allclose(targets, teacher.act_raw(obs), atol=1e-6), "B_0 holds μ_0(s)"
    # ... and not the data's actions on those states.
    rows = {tuple(np.round(s, 5)): a for s, a in zip(data.obs, data.actions)}
    stored = np.stack([rows[tuple(np.round(s, 5))] for s in obs.astype(np.float64)])
    assert np.abs(stored - targets).mean() > 0.05

    data_cfg = dataclasses.replace(cfg, replay_target="data")
    ContinualLearner(bags, tmp_path / "data", data_cfg, progress=False, teacher_cache=tmp_path / "teachers").run()
    buf = load_checkpoint(tmp_path / "data" / "checkpoints" / "task0-phase3.pt")["buffers"]["0"]
    stored = np.stack([rows[tuple(np.round(s, 5))] for s in buf["obs"].numpy().astype(np.float64)])
    assert np.allclose(buf["actions"].numpy(), stored, atol=1e-5), "replay_target=data keeps the stored actions"


def test_two_methods_with_one_seed_distil_bit_identical_teachers(bags, tmp_path):
    results = {}
    for method in ("finetune", "ewc"):  # separate caches: each trains its own teachers
        results[method] = ContinualLearner(bags, tmp_path / method, _cfg(method), progress=False,
                                           teacher_cache=tmp_path / f"cache-{method}").run()
    for task in (0, 1):
        a = torch.load(next((tmp_path / "cache-finetune").glob(f"{results['finetune']['teachers'][f'cheetah-vel-{task}']['key']}.pt")), weights_only=True)
        b = torch.load(next((tmp_path / "cache-ewc").glob(f"{results['ewc']['teachers'][f'cheetah-vel-{task}']['key']}.pt")), weights_only=True)
        assert a["weights"].keys() == b["weights"].keys()
        assert all(torch.equal(a["weights"][k], b["weights"][k]) for k in a["weights"]), f"teacher {task} differs"
    def measured(r):  # what the teachers' records say, without the wall time of training
        return {name: {k: v for k, v in info.items() if k != "train_s"} for name, info in r["teachers"].items()}
    assert measured(results["finetune"]) == measured(results["ewc"])
    # The key follows the seed and the data: another seed or task is another teacher.
    seq, data = load_task_folder(bags)
    cfg = _cfg("finetune")
    k = teacher_key(data[0], cfg.teacher, cfg.teacher_steps, cfg.batch_size, 0, 0)
    assert k == results["finetune"]["teachers"]["cheetah-vel-0"]["key"]
    assert k != teacher_key(data[0], cfg.teacher, cfg.teacher_steps, cfg.batch_size, 1, 0)
    assert k != teacher_key(data[1], cfg.teacher, cfg.teacher_steps, cfg.batch_size, 0, 0)


def test_a_cached_teacher_is_loaded_not_retrained(bags, tmp_path):
    cfg = _cfg("finetune")
    first, _ = _teacher(tmp_path, bags, cfg, 1)
    path = tmp_path / f"{first.info['key']}.pt"
    before = path.stat().st_mtime_ns
    again, _ = _teacher(tmp_path, bags, cfg, 1)
    assert path.stat().st_mtime_ns == before and again.info == first.info
    from ssrl_core.machine import cpu_model
    assert first.info["cpu"] == cpu_model() and first.info["cpu"], "the file records the CPU it was trained on"
    path.write_bytes(b"damaged")
    retrained, _ = _teacher(tmp_path, bags, cfg, 1)
    assert retrained.info["return"] == first.info["return"], "a damaged cache file is retrained, identically"


def test_replay_batch_is_an_unbiased_estimate_of_the_mean_over_buffers():
    rng = np.random.default_rng(0)
    policy = MultiHeadPolicy(5, 2, (16,))
    buffers = {}
    for j, n in enumerate((30, 200, 7)):  # buffers of very different sizes
        obs = rng.normal(size=(n, 5)).astype(np.float32)
        policy.add_head(j, Normalizer(np.zeros(5), np.ones(5)))
        buffers[j] = (obs, rng.uniform(-1, 1, (n, 2)).astype(np.float32))
    policy.add_head(3, Normalizer(np.zeros(5), np.ones(5)))
    replay = ReplayBatches(buffers, policy, task=3)
    with torch.no_grad():
        exact = np.mean([((policy(torch.from_numpy(o), j) - torch.from_numpy(a)) ** 2).mean().item()
                         for j, (o, a) in buffers.items()])
        gen = torch.Generator().manual_seed(0)
        sampled = [replay.loss(policy, 64, gen).item() for _ in range(3000)]
    assert abs(np.mean(sampled) - exact) < 3 * np.std(sampled) / np.sqrt(len(sampled)) + 1e-4
    assert not ReplayBatches(buffers, policy, task=0), "task 0 has no earlier buffer"
