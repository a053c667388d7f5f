"""Task specifications and seeded 5-task sequences for the three task families.

A task is a small serialisable :class:`TaskSpec` (family, index, parameters). A
sequence is drawn from a seed and written to JSON, so every run names exactly which
tasks it learned (paper Sec. V-A, "randomly sampling five distinct tasks").
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FAMILIES = ("ant-dir", "cheetah-vel", "walker-dir")
FAMILY_DIMS = {"ant-dir": (27, 8), "cheetah-vel": (17, 6), "walker-dir": (17, 6)}
"""(observation dim, action dim) of each family's environment."""
"""Names of the supported task families."""

WALKER_PARAM_BASES = {"body_mass": 1.5, "body_inertia": 1.5, "dof_damping": 1.3, "geom_friction": 1.5}
"""Base of the random multiplier ``base ** U(-3, 3)`` per physical parameter (OER walker_dir)."""
WALKER_LOG_SCALE_LIMIT = 3.0
# Shapes of the Walker2d-v5 model arrays that walker-dir tasks rescale.
_WALKER_SHAPES = {"body_mass": (8,), "body_inertia": (8, 3), "dof_damping": (9,), "geom_friction": (8, 3)}


def check_family(family: str) -> str:
    """Return ``family`` if it is known, else raise a ValueError naming the choices."""
    if family not in FAMILIES:
        raise ValueError(f"unknown task family {family!r}; expected one of {', '.join(FAMILIES)}")
    return family


@dataclass(frozen=True)
class TaskSpec:
    """One task of a family.

    Attributes:
        family: ``ant-dir``, ``cheetah-vel`` or ``walker-dir``.
        index: position of the task in its sequence (0-based).
        params: the task's parameters: ``goal_angle`` (rad) for ant-dir,
            ``goal_velocity`` (m/s) for cheetah-vel, per-element multipliers of
            ``body_mass``, ``body_inertia``, ``dof_damping`` and ``geom_friction`` for walker-dir.
    """

    family: str
    index: int
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Human-readable unique name, e.g. ``cheetah-vel-2``."""
        return f"{self.family}-{self.index}"

    def describe(self) -> str:
        """A short text of the task's parameter, for logs and tables."""
        if self.family == "cheetah-vel":
            return f"{self.name} (v_g={self.params['goal_velocity']:.3f} m/s)"
        if self.family == "ant-dir":
            return f"{self.name} (g={math.degrees(self.params['goal_angle']):.1f} deg)"
        return f"{self.name} (randomised physics)"

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {"family": self.family, "index": self.index, "params": self.params}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "TaskSpec":
        """Inverse of :meth:`to_dict`; validates the family and parameters."""
        if not isinstance(d, dict):
            raise ValueError(f"a task spec must be an object, got {d!r}")
        try:
            spec = TaskSpec(family=check_family(d["family"]), index=int(d["index"]), params=dict(d["params"]))
        except KeyError as exc:
            raise ValueError(f"task spec {d!r} lacks field {exc}") from None
        _check_params(spec)
        return spec


def _check_params(spec: TaskSpec) -> None:
    required = {
        "ant-dir": ("goal_angle",),
        "cheetah-vel": ("goal_velocity",),
        "walker-dir": tuple(WALKER_PARAM_BASES),
    }[spec.family]
    missing = [k for k in required if k not in spec.params]
    if missing:
        raise ValueError(f"task {spec.name} lacks parameter(s) {missing}")
    if spec.family == "walker-dir":
        for key, shape in _WALKER_SHAPES.items():
            arr = np.asarray(spec.params[key], dtype=float)
            if arr.shape != shape or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ValueError(f"task {spec.name}: {key} multipliers must be positive, finite, shape {shape}")


@dataclass(frozen=True)
class TaskSequence:
    """An ordered sequence of tasks of one family, drawn from ``seed``."""

    family: str
    seed: int
    tasks: tuple[TaskSpec, ...]

    def __len__(self) -> int:
        return len(self.tasks)

    def __getitem__(self, index: int) -> TaskSpec:
        return self.tasks[index]

    def find(self, key: int | str) -> TaskSpec:
        """Task by index or by name; raises ValueError naming the known tasks."""
        for task in self.tasks:
            if (isinstance(key, int) and task.index == key) or (isinstance(key, str) and task.name == key):
                return task
        known = ", ".join(t.name for t in self.tasks)
        raise ValueError(f"unknown task {key!r} in {self.family} sequence (seed {self.seed}); known: {known}")

    def differs_from(self, other: "TaskSequence") -> str:
        """Why a policy of ``other`` cannot serve this sequence's tasks ("" when it can).

        It can when the family is the same and every task both hold has the same
        parameters (one may hold more tasks: a later checkpoint of the same run)."""
        if other.family != self.family:
            return f"it is for {other.family}, this loop runs {self.family}"
        for mine, theirs in zip(self.tasks, other.tasks):
            if mine != theirs:
                return f"its task {theirs.index} ({theirs.name}) has other parameters than the served one"
        return ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {"family": self.family, "seed": self.seed, "tasks": [t.to_dict() for t in self.tasks]}

    def to_json(self) -> str:
        """Compact JSON text."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "TaskSequence":
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, dict) or not isinstance(d.get("tasks"), list):
            raise ValueError(f"expected an object with a 'tasks' list, got {type(d).__name__}")
        tasks = tuple(TaskSpec.from_dict(t) for t in d["tasks"])
        family = check_family(d["family"])
        if any(t.family != family for t in tasks):
            raise ValueError(f"sequence of family {family} holds tasks of another family")
        return TaskSequence(family=family, seed=int(d["seed"]), tasks=tasks)

    def save(self, path: str | Path) -> None:
        """Write the sequence as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")

    @staticmethod
    def load(path: str | Path) -> "TaskSequence":
        """Read a sequence written by :meth:`save`; ValueError naming the file and the problem."""
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ValueError(f"{path}: cannot read the task sequence file: {exc.strerror or exc}") from None
        try:
            return TaskSequence.from_dict(json.loads(text))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a task sequence ({exc})") from None


def sample_sequence(family: str, seed: int, n_tasks: int = 5) -> TaskSequence:
    """Draw ``n_tasks`` distinct tasks of ``family`` from ``seed``.

    Ant-dir goals ~ U[0, 2π); cheetah-vel targets ~ U[0, 3] m/s (MACAW/OER);
    walker-dir multipliers ``base ** U(-3, 3)`` per model element (OER's rand_param_envs).
    """
    check_family(family)
    if n_tasks < 1:
        raise ValueError(f"n_tasks must be >= 1, got {n_tasks}")
    rng = np.random.default_rng(seed)
    tasks = []
    for index in range(n_tasks):
        if family == "ant-dir":
            params: dict[str, Any] = {"goal_angle": float(rng.uniform(0.0, 2.0 * math.pi))}
        elif family == "cheetah-vel":
            params = {"goal_velocity": float(rng.uniform(0.0, 3.0))}
        else:
            params = {
                key: (base ** rng.uniform(-WALKER_LOG_SCALE_LIMIT, WALKER_LOG_SCALE_LIMIT, _WALKER_SHAPES[key])).tolist()
                for key, base in WALKER_PARAM_BASES.items()
            }
        tasks.append(TaskSpec(family=family, index=index, params=params))
    return TaskSequence(family=family, seed=seed, tasks=tuple(tasks))
