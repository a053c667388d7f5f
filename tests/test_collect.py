"""The SBX SAC collector at smoke scale: the M-R/M slicing contract, the records, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ssrl_core.bag import iter_transitions, read_info, read_transitions
from ssrl_core.collect import ONLINE_KWARGS, bag_path, collect, medium_slice, online_learner
from ssrl_core.config import ALGORITHMS, CollectConfig
from ssrl_core.tasks import TaskSequence


def test_medium_rule_reference_threshold_and_floor():
    evals = [(200, -90.0), (400, -40.0), (600, -10.0), (800, -25.0)]
    sl = medium_slice(evals, base_return=-100.0, fraction=1 / 3, floor=300)
    assert sl.reference == -10.0, "the reference is the best evaluation the run reached"
    assert sl.threshold == pytest.approx(-100.0 + 90.0 / 3)
    assert (sl.medium_step, sl.medium_return) == (400, -40.0), "the first evaluation at or above the threshold"
    assert sl.mr_end == 400, "M-R ends where medium is first reached, when that is past the floor"
    assert medium_slice(evals, -100.0, 1 / 3, floor=700).mr_end == 700, "never fewer transitions than the floor"
    assert medium_slice(evals, -100.0, 1.0, floor=100).medium_step == 600
    with pytest.raises(ValueError, match="without evaluations"):
        medium_slice([], -100.0, 1 / 3, 10)
    # Counting from the better do-nothing floor (ant-dir: standing still), a run that never beats it has no medium.
    assert medium_slice(evals, -70.0, 1 / 3, floor=100).threshold == pytest.approx(-70.0 + 60.0 / 3)
    with pytest.raises(ValueError, match=r"best SAC evaluation \(-10.0\) does not beat the medium base \(-5.0\)"):
        medium_slice(evals, -5.0, 1 / 3, floor=100)
    assert CollectConfig.for_scale("bench", "ant-dir").medium_base == "floor"
    assert CollectConfig.for_scale("bench", "cheetah-vel").medium_base == "random"
    with pytest.raises(ValueError, match="medium_base"):
        CollectConfig.for_scale("smoke", medium_base="zero").validate()


def test_every_configurable_algorithm_has_a_learner_and_settings():
    assert set(ONLINE_KWARGS) == set(ALGORITHMS), "CollectConfig accepts exactly the learners collect can build"
    names = {a: online_learner(a).__name__ for a in ALGORITHMS}
    assert names == {"sac": "SAC", "crossq": "CrossQ"}
    with pytest.raises(ValueError, match="algorithm must be one of sac, crossq"):
        CollectConfig.for_scale("smoke", algorithm="td3").validate()


@pytest.mark.slow
def test_collect_smoke_slices_one_run_and_resumes(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", None)  # re-read TMPDIR
    cfg = CollectConfig.for_scale("smoke", n_tasks=2)
    records = collect(cfg, tmp_path, jobs=1, only=(1,))
    assert not list((tmp_path / "tmp").glob("SB3-*")), "no logger folders left in the temp directory"
    rec = records[0]
    assert rec["task"] == "cheetah-vel-1"
    mr, m = bag_path(tmp_path, "cheetah-vel", "mr", 1), bag_path(tmp_path, "cheetah-vel", "m", 1)
    assert not bag_path(tmp_path, "cheetah-vel", "mr", 0).exists()
    arrays, info = read_transitions(mr)
    stored = json.loads(info.dataset["collection"])
    assert stored["evaluations"] == [list(e) for e in rec["evaluations"]]
    # The medium rule, re-derived from what the file records.
    evals = [tuple(e) for e in stored["evaluations"]]
    assert [s for s, _ in evals] == list(range(cfg.eval_interval, cfg.sac_steps + 1, cfg.eval_interval))
    assert stored["medium_base"] == stored["random_return"], "cheetah-vel counts medium from uniform random"
    sl = medium_slice(evals, stored["medium_base"], cfg.medium_fraction, cfg.mr_floor)
    assert (sl.reference, sl.threshold, sl.medium_step) == (stored["reference_return"], stored["medium_threshold"], stored["medium_step"])
    assert len(arrays) == sl.mr_end == max(sl.medium_step, cfg.mr_floor) >= cfg.mr_floor
    assert stored["warmup_share_mr"] == cfg.learning_starts / len(arrays) <= 0.1
    # Uniform-random warm-up first: its actions spread over [-1, 1] with no learnt structure.
    warm = arrays.actions[: cfg.learning_starts]
    assert warm.min() < -0.8 and warm.max() > 0.8 and abs(warm.mean()) < 0.2
    assert set(arrays.task.tolist()) == {1} and arrays.step.max() == cfg.max_episode_steps - 1
    assert np.allclose(arrays.obs[1:50], arrays.next_obs[:49]), "s' of a step is s of the next"
    assert read_info(mr).dataset["quality"] == "mr" and info.dataset["collector"] == json.dumps(
        {k: v for k, v in sorted(json.loads(info.dataset["collector"]).items())}, sort_keys=True)
    for key in ("random_return", "zero_return", "reference_return", "medium_threshold", "medium_policy_return"):
        assert np.isfinite(float(info.dataset[key]))
    assert stored["mr_episodes"]["count"] >= 1 and stored["mr_episodes"]["max"] >= stored["mr_episodes"]["mean"]
    m_arrays, m_info = read_transitions(m)
    assert len(m_arrays) == cfg.m_transitions and m_info.dataset["quality"] == "m"
    assert m_info.dataset["collection"] == info.dataset["collection"]
    seq = TaskSequence.load(tmp_path / "cheetah-vel" / "sequence.json")
    assert seq.tasks[1].params == json.loads(info.dataset["task"])["params"]
    assert len(list(iter_transitions(m))) == cfg.m_transitions
    from rosbags.highlevel import AnyReader  # standard readers take the float32 transitions too
    with AnyReader([mr]) as reader:
        conns = [c for c in reader.connections if c.topic == "/transition"]
        assert conns[0].msgtype == "std_msgs/msg/Float32MultiArray"
        first = reader.deserialize(next(iter(reader.messages(connections=conns)))[2], conns[0].msgtype)
        assert np.allclose(first.data[:17], arrays.obs[0], atol=1e-6)
        assert sum(1 for _ in reader.messages(connections=conns)) == len(arrays)

    before = mr.stat().st_mtime_ns
    assert collect(cfg, tmp_path, jobs=1, only=(1,)) == [], "a complete task is not collected again"
    assert mr.stat().st_mtime_ns == before
    with pytest.raises(ValueError, match="other settings"):
        collect(CollectConfig.for_scale("smoke", n_tasks=2, m_transitions=150), tmp_path, jobs=1, only=(1,))


@pytest.mark.slow
def test_crossq_snapshot_restores_the_actor_with_its_batch_norm_statistics():
    """The medium policy of a CrossQ run is its actor's parameters *and* batch statistics at t_m."""
    import jax
    import sbx

    from ssrl_core.collect import actor_snapshot, online_learner, restore_actor
    from ssrl_core.envs import TaskEnv

    assert online_learner("crossq") is sbx.CrossQ and online_learner("sac") is sbx.SAC
    env = TaskEnv("ant-dir", max_episode_steps=40)
    model = sbx.CrossQ("MlpPolicy", env, seed=3, learning_starts=20, verbose=0,
                       policy_kwargs={"net_arch": {"pi": [32, 32], "qf": [32, 32]}})
    model.learn(80)
    obs = np.linspace(-0.5, 0.5, 27)
    snap = jax.device_get(actor_snapshot(model.policy.actor_state))  # as a saved run holds it
    before = model.predict(obs, deterministic=True)[0]
    model.learn(80, reset_num_timesteps=False)
    assert not np.allclose(model.predict(obs, deterministic=True)[0], before), "training moved the actor"
    model.policy.actor_state = restore_actor(model.policy.actor_state, snap)
    assert np.array_equal(model.predict(obs, deterministic=True)[0], before)
    stats = jax.tree_util.tree_leaves(snap["batch_stats"])
    assert stats and not all(np.allclose(s, 0) for s in stats), "the batch statistics are part of the snapshot"
    with pytest.raises(ValueError, match="algorithm must be one of sac, crossq"):
        CollectConfig.for_scale("smoke", algorithm="td3").validate()
    assert CollectConfig.for_scale("bench", "ant-dir").algorithm == "crossq"
    assert CollectConfig.for_scale("bench", "cheetah-vel").algorithm == "sac"


def test_config_validation():
    with pytest.raises(ValueError, match="unknown scale"):
        CollectConfig.for_scale("huge")
    with pytest.raises(ValueError, match="sac_steps"):
        CollectConfig.for_scale("smoke", sac_steps=0).validate()
    with pytest.raises(ValueError, match="unknown task family"):
        CollectConfig.for_scale("smoke", family="hopper").validate()
    with pytest.raises(ValueError, match="10 %"):
        CollectConfig.for_scale("smoke", learning_starts=100).validate()
    with pytest.raises(ValueError, match="exceeds the SAC budget"):
        CollectConfig.for_scale("smoke", mr_floor=1000).validate()
    assert CollectConfig.for_scale("bench", "ant-dir").sac_steps > CollectConfig.for_scale("bench", "cheetah-vel").sac_steps
    bench = CollectConfig.for_scale("bench").validate()
    assert bench.mr_floor >= 30_000 and bench.m_transitions >= 10_000 and bench.learning_starts <= 0.1 * bench.mr_floor


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["sac", "crossq"])
def test_a_killed_online_run_resumes_from_its_last_checkpoint_and_loses_no_step(tmp_path, algorithm):
    """``ssrl collect`` is killed (SIGKILL) right after its first saved online run; the same command finishes it."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from ssrl_core.collect_state import load_run, state_dir

    cmd = [str(Path(sys.executable).with_name("ssrl")), "collect", "--scale", "smoke", "--n-tasks", "2", "--tasks", "1",
           "--jobs", "1", "--checkpoint-every", "1", "--algorithm", algorithm, "--out", str(tmp_path)]
    folder = state_dir(tmp_path, "cheetah-vel", 1)
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not (folder / "state.pkl").exists():
        assert first.poll() is None, f"the collector ended before its first checkpoint: {first.stderr.read()[-2000:]}"
        assert time.monotonic() < deadline, "no checkpoint within 300 s"
        time.sleep(0.02)
    os.kill(first.pid, signal.SIGKILL)
    first.wait(30)
    cfg = CollectConfig.for_scale("smoke", n_tasks=2, algorithm=algorithm)
    mr = bag_path(tmp_path, "cheetah-vel", "mr", 1)
    assert not mr.exists(), "the killed run wrote no dataset"
    from dataclasses import asdict
    seq = TaskSequence.load(tmp_path / "cheetah-vel" / "sequence.json")
    saved, _, _ = load_run(folder, {"collector": asdict(cfg), "task": seq.tasks[1].to_dict()})
    assert saved.num_timesteps in (200, 400) and len(saved.steps) == saved.num_timesteps

    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "resuming the saved online run at step" in out.stderr
    assert not folder.exists(), "the saved run is removed once the task's files are written"
    arrays, info = read_transitions(mr)
    stored = json.loads(info.dataset["collection"])
    assert json.loads(info.dataset["collector"])["algorithm"] == algorithm
    assert stored["resumed_at"] == [saved.num_timesteps]
    assert [s for s, _ in stored["evaluations"]] == [200, 400, 600], "the resumed run kept counting SAC steps"
    k = min(saved.num_timesteps, len(arrays))
    assert np.allclose(arrays.obs[:k], np.stack([t.obs for t in saved.steps[:k]]), atol=1e-6), "no step before the kill lost"
    cut = saved.num_timesteps - 1
    if cut < len(arrays):
        assert arrays.truncated[cut] or arrays.terminated[cut], "the episode the kill cut ends there"
        if cut + 1 < len(arrays):
            assert arrays.episode[cut + 1] != arrays.episode[cut] and arrays.step[cut + 1] == 0
