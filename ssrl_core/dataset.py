"""Recordings of the robot's own loop → a dataset folder the continual learner reads.

A recording of recorder_node may hold several tasks (the operator switched over
``/switch_task``), several episodes and a restart of sim_node. :func:`build_dataset`
splits one or more recordings by task into ``<out>/task-<i>.mcap`` (the layout of
:func:`ssrl_core.bag.load_task_folder`), keeping whole episodes; an episode cut by a
switch, a restart or the end of a recording is kept up to the cut, its last transition
marked truncated. Every file records the family, the task sequence, the quality tag and
its provenance (the recordings with their SHA-256, who drove the robot, the sim_node
settings each recording holds).

The learner learns tasks in sequence order from task 0, so the recorded tasks must be
0 .. k-1 of the recorded sequence; with ``renumber`` they become tasks 0 .. k-1 of a new
sequence in the order the robot first met them (the new ``sequence.json`` is written
beside the files, and each file records the task's name in the recorded sequence).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ssrl_core.bag import BagWriter, iter_transitions, read_info
from ssrl_core.data import Transition
from ssrl_core.tasks import TaskSequence, TaskSpec

MIN_TRANSITIONS = 256
"""Fewest transitions of a task worth learning from: one bench batch."""


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read(path: Path, episode_offset: int) -> tuple[TaskSequence, list[list[Transition]], dict[str, str]]:
    """A recording's sequence and its episodes (ids moved past ``episode_offset``), each of one task."""
    info = read_info(path)
    if "sequence" not in info.dataset:
        raise ValueError(f"{path} records no task sequence (was /task_sequence recorded?)")
    try:
        seq = TaskSequence.from_dict(info.json("sequence"))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: metadata 'sequence' is not a task sequence ({exc})") from None
    episodes: list[list[Transition]] = []
    current: tuple[int, int] | None = None
    for t in iter_transitions(path):  # restarts already give fresh episode ids
        if (t.episode, t.task) != current:
            episodes.append([])
            current = (t.episode, t.task)
        episodes[-1].append(replace(t, episode=episode_offset + len(episodes) - 1))
    for ep in episodes:
        last = ep[-1]
        if not (last.terminated or last.truncated):
            ep[-1] = replace(last, truncated=True)  # cut by a switch, a restart or the end of the recording
    return seq, episodes, info.dataset


def _driver(meta: dict[str, str]) -> list[Any]:
    """Who drove the robot in a recording: the checkpoints policy_node announced ([] = external)."""
    text = meta.get("driver", "external")
    if text == "external":
        return []
    try:
        found = json.loads(text)
    except ValueError:
        return [text]
    return found if isinstance(found, list) else [found]


def _simulator(meta: dict[str, str]) -> list[Any]:
    """The sim_node settings a recording holds ([] when the recorder saw none)."""
    try:
        found = json.loads(meta.get("simulator", "[]"))
    except ValueError:
        return []
    return found if isinstance(found, list) else [found]


def build_dataset(recordings: list[str | Path], out: str | Path, quality: str = "recorded",
                  min_transitions: int = MIN_TRANSITIONS, renumber: bool = False,
                  digests: list[str] | None = None) -> dict[str, Any]:
    """Split ``recordings`` by task into ``<out>/task-<i>.mcap``; a report per task.

    ``digests`` are the recordings' :func:`file_sha256` when the caller has them already.

    Raises:
        ValueError: recordings of different families or sequences, a task with fewer
            than ``min_transitions`` transitions, recorded tasks that are not 0 .. k-1
            (without ``renumber``), or an existing dataset file in ``out``.
    """
    paths = [Path(p) for p in recordings]
    if not paths:
        raise ValueError("no recordings given")
    out = Path(out)
    existing = sorted(out.glob("task-*.mcap")) + [p for p in [out / "sequence.json"] if p.exists()]
    if existing:
        raise ValueError(f"{existing[0]} already exists; build into a folder without a dataset")
    sequence: TaskSequence | None = None
    by_task: dict[int, list[list[Transition]]] = {}
    first_seen: list[int] = []
    drivers: list[Any] = []
    provenance: list[dict[str, Any]] = []
    n_episodes = 0
    for k, path in enumerate(paths):
        seq, episodes, meta = _read(path, n_episodes)
        n_episodes += len(episodes)
        if sequence is None:
            sequence = seq
        elif seq != sequence:
            raise ValueError(f"{path} records another task sequence ({seq.family}, seed {seq.seed}) than {paths[0]} "
                             f"({sequence.family}, seed {sequence.seed}); build one dataset per sequence")
        for ep in episodes:
            task = ep[0].task
            if task not in by_task:
                by_task[task] = []
                first_seen.append(task)
            by_task[task].append(ep)
        driver = _driver(meta)
        drivers += [d for d in driver if d not in drivers]
        provenance.append({"recording": str(path), "sha256": digests[k] if digests else file_sha256(path), "driver": driver or "external",
                           "simulator": _simulator(meta) or "unknown"})
    assert sequence is not None
    for task in first_seen:
        n = sum(len(ep) for ep in by_task[task])
        if n < min_transitions:
            raise ValueError(f"task {sequence.find(task).name} has {n} transitions in the recordings, fewer than the "
                             f"{min_transitions} needed to learn from")
    if renumber:
        order = first_seen
        out_seq = TaskSequence(sequence.family, sequence.seed,
                               tuple(TaskSpec(sequence.family, i, sequence.find(t).params) for i, t in enumerate(order)))
    else:
        order = sorted(first_seen)
        if order != list(range(len(order))):
            missing = sorted(set(range(max(order) + 1)) - set(order))
            raise ValueError(f"the recordings hold tasks {order} of the sequence; the learner learns from task 0 in "
                             f"order, so tasks {missing} are missing (record them, or renumber the recorded tasks)")
        out_seq = TaskSequence(sequence.family, sequence.seed, sequence.tasks[: len(order)])
    targets = [out / f"task-{i}.mcap" for i in range(len(order))]
    report: dict[str, Any] = {"family": sequence.family, "recordings": provenance, "tasks": {}}
    for new_index, task in enumerate(order):
        spec = out_seq[new_index]
        recorded_name = sequence.find(task).name
        meta = {"family": sequence.family, "task": json.dumps(spec.to_dict()), "sequence": out_seq.to_json(),
                "quality": quality, "recorded_task": recorded_name, "provenance": json.dumps(provenance),
                "driver": json.dumps(drivers) if drivers else "external"}
        writer = BagWriter(targets[new_index], meta)
        steps = [replace(t, task=new_index) for ep in by_task[task] for t in ep]
        try:
            for k, t in enumerate(steps):
                writer.write_transition(t, k)
        except BaseException:
            writer.abort()
            raise
        returns = [float(sum(t.reward for t in ep)) for ep in by_task[task]]
        stats = {"transitions": len(steps), "episodes": len(returns), "return_mean": float(np.mean(returns)),
                 "return_min": float(np.min(returns)), "return_max": float(np.max(returns))}
        writer.close({"n_episodes": len(returns)})
        report["tasks"][spec.name] = {"recorded_as": recorded_name, **stats}
    out_seq.save(out / "sequence.json")
    return report
