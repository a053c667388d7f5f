"""Recordings with switches and a sim_node restart → a dataset folder the learner reads."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ssrl_core.bag import BagWriter, iter_transitions, load_task_folder, read_info
from ssrl_core.cli import main
from ssrl_core.data import Transition
from ssrl_core.dataset import build_dataset
from ssrl_core.tasks import TaskSequence, sample_sequence

SEQ = sample_sequence("cheetah-vel", 0)


def _episode(rng, task: int, episode: int, length: int, end: bool = True) -> list[Transition]:
    out = []
    for step in range(length):
        out.append(Transition(rng.normal(size=17), rng.uniform(-1, 1, 6), float(task + 1), rng.normal(size=17), False,
                              end and step == length - 1, task, episode, step))
    return out


def _recording(path, parts: list[Transition], seq: TaskSequence = SEQ):
    w = BagWriter(path, {"recorder": "recorder_node", "family": seq.family, "sequence": seq.to_json()})
    for k, t in enumerate(parts):
        w.write_transition(t, k)
    return w.close()


def test_switches_and_a_restart_become_one_file_per_task(tmp_path, capsys):
    rng = np.random.default_rng(0)
    # Recording 1: task 0 (a whole episode, then one cut by a switch at step 12), task 2, then sim_node restarts
    # (episode ids from 0 again) on task 0.
    first = (_episode(rng, 0, 0, 40) + _episode(rng, 0, 1, 12, end=False) + _episode(rng, 2, 2, 40)
             + _episode(rng, 0, 0, 25, end=False))
    second = _episode(rng, 1, 0, 40) + _episode(rng, 1, 1, 40)  # another recording: task 1
    a, b = _recording(tmp_path / "a.mcap", first), _recording(tmp_path / "b.mcap", second)
    report = build_dataset([a, b], tmp_path / "data", min_transitions=20)
    assert list(report["tasks"]) == ["cheetah-vel-0", "cheetah-vel-1", "cheetah-vel-2"]
    assert report["tasks"]["cheetah-vel-0"]["transitions"] == 40 + 12 + 25 and report["tasks"]["cheetah-vel-0"]["episodes"] == 3
    assert report["tasks"]["cheetah-vel-1"] == {"recorded_as": "cheetah-vel-1", "transitions": 80, "episodes": 2,
                                                "return_mean": 80.0, "return_min": 80.0, "return_max": 80.0}
    seq, data = load_task_folder(tmp_path / "data")
    assert seq.tasks == SEQ.tasks[:3] and [len(d) for d in data] == [77, 80, 40]
    task0 = list(iter_transitions(tmp_path / "data" / "task-0.mcap"))
    ends = [t for t in task0 if t.terminated or t.truncated]
    assert [(t.step, t.truncated) for t in ends] == [(39, True), (11, True), (24, True)], "cut episodes end truncated"
    assert len({t.episode for t in task0}) == 3, "the restarted episode 0 is a new episode"
    assert all(np.array_equal(x.obs, y.obs) for x, y in zip(task0, first[:52] + first[92:]))
    info = read_info(tmp_path / "data" / "task-0.mcap")
    assert info.dataset["quality"] == "recorded" and info.dataset["driver"] == "external"
    assert [r["recording"] for r in info.json("provenance")] == [str(a), str(b)] and len(info.json("provenance")[0]["sha256"]) == 64
    assert TaskSequence.load(tmp_path / "data" / "sequence.json").tasks == SEQ.tasks[:3]
    assert main(["dataset", str(a), str(b), "--out", str(tmp_path / "data"), "--min-transitions", "20"]) == 2
    assert "already exists" in capsys.readouterr().err


def test_refusals_name_the_problem(tmp_path, capsys):
    rng = np.random.default_rng(1)
    only2 = _recording(tmp_path / "two.mcap", _episode(rng, 0, 0, 30) + _episode(rng, 2, 1, 30))
    assert main(["dataset", str(only2), "--out", str(tmp_path / "d1"), "--min-transitions", "10"]) == 2
    assert "tasks [1] are missing" in capsys.readouterr().err
    assert main(["dataset", str(only2), "--out", str(tmp_path / "d2"), "--min-transitions", "10", "--renumber"]) == 0
    renumbered = TaskSequence.load(tmp_path / "d2" / "sequence.json")
    assert [t.params for t in renumbered.tasks] == [SEQ[0].params, SEQ[2].params]
    assert read_info(tmp_path / "d2" / "task-1.mcap").dataset["recorded_task"] == "cheetah-vel-2"
    assert "| cheetah-vel-1 | cheetah-vel-2 | 30 | 1 |" in capsys.readouterr().out
    assert main(["dataset", str(only2), "--out", str(tmp_path / "d3"), "--renumber"]) == 2
    assert "task cheetah-vel-0 has 30 transitions in the recordings, fewer than the 256 needed" in capsys.readouterr().err
    walker = _recording(tmp_path / "w.mcap", [replace(t, task=0) for t in _episode(rng, 0, 0, 30)],
                        sample_sequence("walker-dir", 0))
    assert main(["dataset", str(only2), str(walker), "--out", str(tmp_path / "d4"), "--min-transitions", "10"]) == 2
    assert "records another task sequence (walker-dir, seed 0)" in capsys.readouterr().err
    w = BagWriter(tmp_path / "noseq.mcap", {"recorder": "recorder_node"})
    for t in _episode(rng, 0, 0, 5):
        w.write_transition(t, 0)
    w.close()
    assert main(["dataset", str(tmp_path / "noseq.mcap"), "--out", str(tmp_path / "d5")]) == 2
    assert "records no task sequence" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no recordings"):
        build_dataset([], tmp_path / "d6")


def test_a_finished_run_continues_with_new_tasks_without_training_the_old_ones(tmp_path):
    import shutil

    from ssrl_core.config import LearnConfig
    from ssrl_core.continual import ContinualLearner
    from tests.learner.synthetic import write_task_folder

    three = write_task_folder(tmp_path / "three", n_tasks=3, episodes=2, length=30)
    two = tmp_path / "two"
    two.mkdir()
    for i in range(2):
        shutil.copy(three / f"task-{i}.mcap", two / f"task-{i}.mcap")
    cfg = LearnConfig.for_scale("smoke", method="ss-rl", steps=30)
    first = ContinualLearner(two, tmp_path / "run", cfg, progress=False).run()
    later = ContinualLearner(three, tmp_path / "run", cfg, progress=False).run()
    assert len(later["matrix"]) == 3 and later["matrix"][:2] == [row + [None] for row in first["matrix"]]
    assert later["episodes"][:2] == [row + [None] for row in first["episodes"]]
    assert {k: v for k, v in later["timings"].items() if k.startswith(("task0", "task1"))} == first["timings"], \
        "tasks 0 and 1 are not trained again"
    assert "task2_phase1_s" in later["timings"] and later["matrix"][2][2] is not None
    with pytest.raises(ValueError, match="another config"):
        ContinualLearner(three, tmp_path / "run", LearnConfig.for_scale("smoke", method="ss-rl", steps=31),
                         progress=False).run()
