"""A task's SAC run saved between sessions, so that a run longer than one sitting finishes in parts.

Every ``checkpoint_every`` evaluations the collector writes, into
``<out>/.resume/<family>/task-<i>/``: SAC's model (SBX ``save``: networks, optimiser
states, entropy coefficient, random key), its replay buffer, every step recorded so far
(the online buffer M-R is sliced from, as arrays), the evaluations with the actor
parameters of each, and the wall time so far. The model and buffer are written under new
names and ``state.pkl``, which names them, is replaced last, so a kill at any moment leaves the previous
complete checkpoint. A resumed run starts a new episode where the saved one was cut (that
episode's last recorded step is marked truncated, as a switch would be); it is otherwise
the same SAC run, not a bit-identical replay of an uninterrupted one. The folder is
removed once the task's files are written.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ssrl_core.data import Transition

FORMAT = "ssrl-collect-state/1"


def state_dir(out: str | Path, family: str, task_index: int) -> Path:
    """Where a task's unfinished SAC run is kept: ``<out>/.resume/<family>/task-<i>``."""
    return Path(out) / ".resume" / family / f"task-{task_index}"


@dataclass
class RunState:
    """What a resumed collection needs besides SAC's own files."""

    settings: dict[str, Any]
    """The collector settings and the task; a saved run is resumed only under the same ones."""
    num_timesteps: int
    evals: list[tuple[int, float]]
    snapshots: dict[int, Any]
    """Actor parameters (NumPy pytrees) at every evaluation step."""
    steps: list[Transition]
    episode: int
    wall_s: float
    resumed_at: list[int] = field(default_factory=list)


def _pack(steps: list[Transition]) -> dict[str, np.ndarray]:
    if not steps:
        return {}
    return {"obs": np.stack([t.obs for t in steps]), "action": np.stack([t.action for t in steps]),
            "reward": np.array([t.reward for t in steps]), "next_obs": np.stack([t.next_obs for t in steps]),
            "terminated": np.array([t.terminated for t in steps]), "truncated": np.array([t.truncated for t in steps]),
            "task": np.array([t.task for t in steps]), "episode": np.array([t.episode for t in steps]),
            "step": np.array([t.step for t in steps])}


def _unpack(arrays: dict[str, np.ndarray]) -> list[Transition]:
    if not arrays:
        return []
    return [Transition(arrays["obs"][k], arrays["action"][k], float(arrays["reward"][k]), arrays["next_obs"][k],
                       bool(arrays["terminated"][k]), bool(arrays["truncated"][k]), int(arrays["task"][k]),
                       int(arrays["episode"][k]), int(arrays["step"][k])) for k in range(len(arrays["reward"]))]


def save_run(folder: Path, model: Any, state: RunState) -> None:
    """Write SAC's model and buffer and ``state`` atomically (the previous checkpoint stays until this one is whole)."""
    import jax

    folder.mkdir(parents=True, exist_ok=True)
    n = state.num_timesteps
    model_file, buffer_file = folder / f"sac-{n}.zip", folder / f"buffer-{n}.pkl"
    model.save(model_file)
    model.save_replay_buffer(buffer_file)
    body = {"format": FORMAT, "settings": state.settings, "num_timesteps": n, "evals": state.evals,
            "snapshots": {k: jax.device_get(v) for k, v in state.snapshots.items()}, "steps": _pack(state.steps),
            "episode": state.episode, "wall_s": state.wall_s, "resumed_at": state.resumed_at,
            "model": model_file.name, "buffer": buffer_file.name}
    tmp = folder / f"state.pkl.{os.getpid()}.part"
    with open(tmp, "wb") as f:
        pickle.dump(body, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, folder / "state.pkl")
    for old in list(folder.glob("sac-*.zip")) + list(folder.glob("buffer-*.pkl")):
        if old.name not in (model_file.name, buffer_file.name):
            old.unlink()


def load_run(folder: Path, settings: dict[str, Any]) -> tuple[RunState, Path, Path] | None:
    """The saved run in ``folder`` (state, model file, buffer file), or None when there is none.

    Raises:
        ValueError: the folder holds a run of other settings, or a damaged state file.
    """
    path = folder / "state.pkl"
    if not path.exists():
        return None
    try:
        with open(path, "rb") as f:
            body = pickle.load(f)
        if body.get("format") != FORMAT:
            raise ValueError(f"format {body.get('format')!r}")
    except Exception as exc:  # noqa: BLE001 - any unreadable state is reported the same way
        raise ValueError(f"{path} is not a readable collection state ({exc}); remove {folder} to start the task over") from None
    if body["settings"] != settings:
        raise ValueError(f"{path} is a run of other settings {body['settings']}; remove {folder} to start the task over")
    steps = _unpack(body["steps"])
    if steps and not (steps[-1].terminated or steps[-1].truncated):
        steps[-1] = replace(steps[-1], truncated=True)  # the episode the saved run was in is cut here
    state = RunState(body["settings"], body["num_timesteps"], [tuple(e) for e in body["evals"]], body["snapshots"], steps,
                     body["episode"], body["wall_s"], list(body["resumed_at"]))
    return state, folder / body["model"], folder / body["buffer"]
