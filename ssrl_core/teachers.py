"""The per-task TD3+BC teachers μ_i, trained once and shared by every method.

With the ``sequential`` schedule (the default), μ_i is trained first on D_i and then
distilled into π (paper Sec. IV-C: "first ... obtain the policy μ_i, and then learn the
policy to our multi-head neural network through supervised learning"; OER's
``clone_finish``). A teacher depends only on the task's data, the seed and the teacher
settings, so it is cached under a hash of exactly those (:func:`teacher_key`): every
method of a table distils the same, bit-identical μ_i, and the comparison measures only
what each method does to protect old tasks. The device is not part of the key: a cache
file holds CPU tensors and loads onto any device. Nor is the CPU, so that a kept file is
shared across machines; but another CPU trains another μ_i from the same key, so each file
records the CPU it was trained on (``info["cpu"]``) beside its own-task return.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from ssrl_core.checkpoint import on_host
from ssrl_core.config import LearnConfig, TD3BCConfig
from ssrl_core.data import TransitionArrays
from ssrl_core.device import generator, host, resolve_device, tensor
from ssrl_core.evaluate import episode_returns
from ssrl_core.machine import cpu_model
from ssrl_core.networks import Normalizer, set_seed
from ssrl_core.tasks import TaskSpec
from ssrl_core.td3bc import TD3BC

log = logging.getLogger(__name__)

FORMAT = "ssrl-teacher/1"


def data_hash(d: TransitionArrays) -> str:
    """SHA-1 of a dataset's content (states, actions, rewards, next states, flags) in float32."""
    h = hashlib.sha1()
    for x in (d.obs, d.actions, d.rewards, d.next_obs, d.terminated, d.truncated):
        h.update(np.ascontiguousarray(x, dtype=np.float32).tobytes())
    return h.hexdigest()


def teacher_seed(seed: int, task: int) -> int:
    """Seed of μ_task's training (independent of the method)."""
    return seed * 100_003 + task * 101 + 7


def teacher_key(d: TransitionArrays, teacher: TD3BCConfig, steps: int, batch_size: int, seed: int, task: int) -> str:
    """Cache key of μ_task: the data's content, the TD3+BC settings, the budget and the seed."""
    return _key(data_hash(d), teacher, steps, batch_size, seed, task)


def _key(digest: str, teacher: TD3BCConfig, steps: int, batch_size: int, seed: int, task: int) -> str:
    text = json.dumps({"data": digest, "teacher": asdict(teacher), "steps": steps, "batch_size": batch_size,
                       "seed": teacher_seed(seed, task)}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def train_teacher(d: TransitionArrays, teacher: TD3BCConfig, steps: int, batch_size: int, seed: int,
                  progress: Callable[[int], Any] | None = None, should_stop: Callable[[], bool] | None = None,
                  on_update: Callable[[int, TD3BC], None] | None = None,
                  device: torch.device | str = "cpu") -> TD3BC | None:
    """TD3+BC on D (states normalised by D's statistics) for ``steps`` updates on ``device``; None when stopped.

    ``on_update(step, model)`` is called after every update (to measure a learning curve;
    it must not draw from torch's random generator). D goes onto the device once and the
    batches are drawn there.
    """
    dev = resolve_device(device)
    set_seed(seed)
    norm = Normalizer.fit(d.obs)
    model = TD3BC(d.obs.shape[1], d.actions.shape[1], teacher, dev)
    o, o2 = tensor(norm(d.obs), dev), tensor(norm(d.next_obs), dev)
    a, r, done = tensor(d.actions, dev), tensor(d.rewards, dev), tensor(d.terminated, dev)
    gen = generator(dev, seed)
    for step in range(1, steps + 1):
        if should_stop is not None and should_stop():
            return None
        i = torch.randint(len(o), (batch_size,), generator=gen, device=dev)
        model.update(o[i], a[i], r[i], o2[i], done[i])
        if progress is not None:
            progress(1)
        if on_update is not None:
            on_update(step, model)
    return model


class Teacher:
    """A trained μ_i with the normalisation of its data and what was measured of it."""

    def __init__(self, model: TD3BC, norm: Normalizer, info: dict[str, Any]):
        self.model, self.norm, self.info = model, norm, info
        self.device = next(model.parameters()).device

    def act_normalised(self, obs_normalised: torch.Tensor) -> torch.Tensor:
        """μ_i(s) for states already normalised by D_i's statistics."""
        return self.model.act(obs_normalised)

    def act_raw(self, obs: np.ndarray) -> np.ndarray:
        """μ_i(s) for raw observations (NumPy in, NumPy out)."""
        return host(self.model.act(tensor(self.norm(obs), self.device)))


def load_or_train(cache: str | Path, d: TransitionArrays, task: TaskSpec, cfg: LearnConfig,
                  progress: Callable[[int], Any] | None = None, should_stop: Callable[[], bool] | None = None,
                  on_update: Callable[[int, TD3BC], None] | None = None,
                  device: torch.device | str = "cpu") -> Teacher | None:
    """μ_task from ``<cache>/<key>.pt`` (onto ``device``), trained and written atomically when absent; None when stopped.

    What the teacher depends on is read from ``cfg``: its TD3+BC settings, ``teacher_steps``,
    ``batch_size`` and ``seed``, and ``eval_episodes``, ``max_episode_steps`` for its record.

    The file also records μ_task's own-task return over the learner's evaluation episodes
    (``info["return"]``; reset seeds ``seed*1000 + k``, the ceiling of distillation).
    """
    teacher, steps, batch_size, seed = cfg.teacher, cfg.teacher_steps, cfg.batch_size, cfg.seed
    eval_episodes, max_episode_steps = cfg.eval_episodes, cfg.max_episode_steps
    digest = data_hash(d)  # hashed once: for the key and the record
    key = _key(digest, teacher, steps, batch_size, seed, task.index)
    path = Path(cache) / f"{key}.pt"
    norm = Normalizer.fit(d.obs)
    if path.exists():
        try:
            ck = torch.load(path, map_location="cpu", weights_only=True)
            if ck.get("format") == FORMAT:
                model = TD3BC(d.obs.shape[1], d.actions.shape[1], teacher, resolve_device(device))
                model.load_state_dict(ck["weights"])
                return Teacher(model, norm, json.loads(ck["info"]))
        except Exception as exc:  # a damaged cache file is retrained, not trusted
            log.warning("%s: unreadable teacher cache file (%s); training it again", path, exc)
    start = time.time()
    model = train_teacher(d, teacher, steps, batch_size, teacher_seed(seed, task.index), progress, should_stop, on_update,
                          device)
    if model is None:
        return None
    seconds = time.time() - start
    t = Teacher(model, norm, {})
    returns = episode_returns(t.act_raw, task, eval_episodes, seed * 1000, max_episode_steps)
    t.info = {"key": key, "task": task.name, "steps": steps, "seed": seed, "train_s": round(seconds, 1),
              "returns": returns, "return": float(np.mean(returns)), "data_hash": digest, "cpu": cpu_model()}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.part")
    torch.save({"format": FORMAT, "weights": on_host(model.state_dict()), "info": json.dumps(t.info)}, tmp)  # any device
    os.replace(tmp, path)
    log.info("teacher %s: %d updates in %.0f s, own-task return %.1f", task.name, steps, seconds, t.info["return"])
    return t
