"""Task families: specs, seeded sequences, Gymnasium API and task-dependent rewards."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from ssrl_core.envs import CHEETAH_CTRL_COST, TaskEnv, env_dims, make_env
from ssrl_core.tasks import FAMILIES, TaskSequence, TaskSpec, sample_sequence


@pytest.mark.parametrize("family", FAMILIES)
def test_check_env_and_dims(family):
    env = TaskEnv(family, sample_sequence(family, 1)[2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Box bounds of +-inf are MuJoCo's own
        check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (env_dims(family)[0],) and env.action_space.shape == (env_dims(family)[1],)
    assert info["task"] == 2


def test_sequence_is_seeded_distinct_and_serialisable(tmp_path):
    a, b, c = sample_sequence("cheetah-vel", 7), sample_sequence("cheetah-vel", 7), sample_sequence("cheetah-vel", 8)
    assert a == b and a != c and len(a) == 5
    assert len({t.params["goal_velocity"] for t in a.tasks}) == 5
    assert all(0.0 <= t.params["goal_velocity"] <= 3.0 for t in a.tasks)
    path = tmp_path / "seq.json"
    w = sample_sequence("walker-dir", 3)
    w.save(path)
    assert TaskSequence.load(path) == w
    assert a.find("cheetah-vel-2") is a.tasks[2]
    with pytest.raises(ValueError, match="unknown task 7"):
        a.find(7)
    with pytest.raises(ValueError, match="unknown task family"):
        sample_sequence("hopper", 0)
    with pytest.raises(ValueError, match="lacks parameter"):
        TaskSpec.from_dict({"family": "ant-dir", "index": 0, "params": {}})


def _rollout(env: TaskEnv, actions: np.ndarray, seed: int = 0):
    env.reset(seed=seed)
    return [env.step(a) for a in actions]


def test_cheetah_vel_reward_follows_target():
    seq = sample_sequence("cheetah-vel", 0)
    actions = np.random.default_rng(0).uniform(-1, 1, (60, 6))
    out = {}
    for task in seq.tasks[:2]:
        out[task.params["goal_velocity"]] = _rollout(make_env(task), actions)
    (g1, r1), (g2, r2) = out.items()
    for a, (o1, rew1, _, _, i1), (o2, rew2, _, _, i2) in zip(actions, r1, r2):
        assert np.array_equal(o1, o2), "the target must not change the physics"
        v = i1["x_velocity"]
        ctrl = -CHEETAH_CTRL_COST * float(np.sum(np.square(a)))
        assert rew1 == pytest.approx(-abs(v - g1) + ctrl) and rew2 == pytest.approx(-abs(v - g2) + ctrl)
    assert not np.allclose([r[1] for r in r1], [r[1] for r in r2])
    assert all(not r[2] for r in r1), "cheetah-vel never terminates"


def test_ant_dir_reward_projects_velocity_on_goal():
    actions = np.random.default_rng(1).uniform(-1, 1, (30, 8))
    east = _rollout(make_env(TaskSpec("ant-dir", 0, {"goal_angle": 0.0})), actions)
    north = _rollout(make_env(TaskSpec("ant-dir", 1, {"goal_angle": math.pi / 2})), actions)
    for (_, re, _, _, ie), (_, rn, _, _, inn) in zip(east, north):
        assert re - rn == pytest.approx(ie["x_velocity"] - inn["y_velocity"])
        assert re == pytest.approx(ie["x_velocity"] + ie["reward_ctrl"] + ie["reward_contact"] + ie["reward_survive"])
    for a, (_, _, _, _, ie) in zip(actions, east):
        assert ie["reward_ctrl"] == pytest.approx(-0.5 * np.sum(np.square(a)))



def test_ant_terminates_outside_height_range():
    env = make_env(TaskSpec("ant-dir", 0, {"goal_angle": 0.0}))
    env.reset(seed=0)
    env.mj_data.qpos[2] = 1.5  # lift the torso above 1.0
    _, _, terminated, _, _ = env.step(np.zeros(8))
    assert terminated


def test_walker_dir_changes_physics_not_reward_formula():
    seq = sample_sequence("walker-dir", 0)
    actions = np.random.default_rng(2).uniform(-1, 1, (20, 6))
    e0, e1 = make_env(seq[0]), make_env(seq[1])
    assert not np.allclose(e0.mj_model.body_mass, e1.mj_model.body_mass)
    r0, r1 = _rollout(e0, actions), _rollout(e1, actions)
    assert not np.allclose(r0[-1][0], r1[-1][0]), "different physics must give different states"
    for _, rew, _, _, info in r0:
        assert rew == pytest.approx(info["reward_forward"] + info["reward_survive"] + info["reward_ctrl"])
    e0.set_task(seq[1])
    assert np.allclose(e0.mj_model.body_mass, e1.mj_model.body_mass), "switching restores base × multipliers"


def test_truncation_and_action_clipping():
    env = TaskEnv("cheetah-vel", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(np.full(6, 5.0))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]
    _, _, _, _, info = env.step(np.full(6, 5.0))
    assert info["reward_ctrl"] == pytest.approx(-CHEETAH_CTRL_COST * 6.0), "actions are clipped to [-1, 1]"


def test_cheetah_model_without_settotalmass_has_the_same_physics(tmp_path, monkeypatch):
    """The deprecated compiler attribute is gone; masses, inertias and a rollout agree to rounding."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes the original model's warning to MUJOCO_LOG.TXT here
    import mujoco
    from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv

    from ssrl_core.envs import CHEETAH_TOTAL_MASS, cheetah_xml

    assert "settotalmass" not in open(cheetah_xml()).read()
    ours = TaskEnv("cheetah-vel")
    original = HalfCheetahEnv()  # Gymnasium's own file, with settotalmass (warns once, here only)
    assert ours.mj_model.body_mass.sum() == pytest.approx(CHEETAH_TOTAL_MASS, rel=1e-12)
    assert np.allclose(ours.mj_model.body_mass, original.unwrapped.model.body_mass, rtol=1e-12)
    assert np.allclose(ours.mj_model.body_inertia, original.unwrapped.model.body_inertia, rtol=1e-10)
    obs_a, _ = ours.env.reset(seed=3)
    obs_b, _ = original.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(20):  # the dynamics are chaotic: rounding-level (1e-15) differences grow past 1e-9 later
        a = rng.uniform(-1, 1, 6)
        obs_a = ours.env.step(a)[0]
        obs_b = original.step(a)[0]
    assert np.allclose(obs_a, obs_b, rtol=1e-9, atol=1e-9)
    assert mujoco.MjModel.from_xml_path(cheetah_xml()).nbody == original.unwrapped.model.nbody
