"""Every continual method through one shared tester, and the method-specific guarantees."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from ssrl_core.baselines import SEQUENTIAL, make_method
from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.config import LearnConfig, METHODS
from ssrl_core.continual import ContinualLearner
from ssrl_core.networks import Normalizer
from ssrl_core.policy import FREE, MultiHeadPolicy, relative_drift
from tests.learner.synthetic import write_task_folder


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    return write_task_folder(tmp_path_factory.mktemp("bags"), n_tasks=2, episodes=4, length=40)


def _cfg(method: str, **kw) -> LearnConfig:
    return LearnConfig.for_scale("smoke", **{"method": method, "steps": 80, "eval_interval": 80, **kw})


@pytest.mark.parametrize("method", METHODS)
def test_shared_fit_save_load_resume(method, bags, tmp_path):
    """Fit a few steps, checkpoint, resume from the task-0 checkpoint, same results."""
    cfg = _cfg(method)
    full = ContinualLearner(bags, tmp_path / "full", cfg, progress=False).run()
    assert full["matrix"][-1][0] is not None and full["matrix"][-1][1] is not None
    assert np.isfinite(full["PER"])
    for row, episodes in zip(full["matrix"], full["episodes"]):  # each entry is the mean of its evaluation episodes
        for mean, returns in zip(row, episodes):
            assert (mean is None) == (returns is None)
            if returns is not None:
                assert len(returns) == cfg.eval_episodes and np.mean(returns) == pytest.approx(mean)
    ck = load_checkpoint(tmp_path / "full" / "checkpoints" / "latest.pt")
    assert MultiHeadPolicy.from_checkpoint_state(ck["policy"]).tasks == [0, 1]
    if method == "multitask":
        return
    # Stop right after task 0's last checkpoint, resume in a new learner: the same run.
    count = []
    stopping = ContinualLearner(bags, tmp_path / "resumed", cfg, progress=False, should_stop=lambda: len(count) >= 3,
                                on_event=lambda k, i: count.append(k) if k == "checkpoint" else None)
    assert stopping.run() == {"stopped": True}
    resumed = ContinualLearner(bags, tmp_path / "resumed", cfg, progress=False).run()
    assert resumed["matrix"] == full["matrix"] and resumed["curves"] == full["curves"]
    assert resumed["episodes"] == full["episodes"]


def test_registry_matches_methods():
    assert set(SEQUENTIAL) | {"multitask"} == set(METHODS)


def test_packnet_freezes_task_weights_and_masks_later_ones(bags, tmp_path):
    cfg = _cfg("packnet")
    learner = ContinualLearner(bags, tmp_path / "run", cfg, progress=False)
    learner.run()
    after0 = MultiHeadPolicy.from_checkpoint_state(load_checkpoint(tmp_path / "run" / "checkpoints" / "task0-phase3.pt")["policy"])
    final_ck = load_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt")
    final = MultiHeadPolicy.from_checkpoint_state(final_ck["policy"])
    owner = final.trunk_owner
    share0 = np.mean([float((o == 0).float().mean()) for o in owner.values()])
    assert 0.4 < share0 < 0.6, "with 2 tasks, task 0 keeps half of the trunk weights"
    for name, p in final.trunk.named_parameters():
        before = dict(after0.trunk.named_parameters())[name]
        if name in owner:
            assert torch.equal(p[owner[name] == 0], before[owner[name] == 0]), "task 0's weights are frozen"
        else:
            assert torch.equal(p, before), "biases are frozen after the first task"
    x = np.random.default_rng(0).normal(size=(16, 17))
    np.testing.assert_array_equal(final.numpy_head(0)(x), after0.numpy_head(0)(x))
    assert not np.array_equal(final.numpy_head(1)(x), final.numpy_head(0)(x))


def test_packnet_old_heads_ignore_the_weights_released_for_the_task_in_training():
    """Head j < newest uses no free weight (owner FREE), however large; the newest head, which trains them, does."""
    torch.manual_seed(0)
    policy = MultiHeadPolicy(5, 2, (8, 8))
    for task in (0, 1):
        policy.add_head(task, Normalizer(np.zeros(5, np.float32), np.ones(5, np.float32)))
    owner = {n: torch.where(torch.rand_like(p) < 0.5, 0, FREE).long() for n, p in policy.trunk.named_parameters()
             if n.endswith("weight")}
    policy.trunk_owner = owner
    x = np.random.default_rng(1).normal(size=(16, 5))
    old_head, new_head = policy.numpy_head(0)(x), policy.numpy_head(1)(x)
    with torch.no_grad():
        for n, p in policy.trunk.named_parameters():
            if n in owner:
                p[owner[n] == FREE] *= 100.0
    np.testing.assert_array_equal(policy.numpy_head(0)(x), old_head)
    assert not np.allclose(policy.numpy_head(1)(x), new_head)


def test_packnet_curve_of_an_old_head_is_flat_while_the_next_task_trains(bags, tmp_path):
    """Head 0 is evaluated on the same episodes at every curve point, and while task 1 trains it uses only
    task 0's frozen weights, so its return is the same at each of task 1's points."""
    cfg = _cfg("packnet", steps=80, eval_interval=20)
    results = ContinualLearner(bags, tmp_path / "run", cfg, progress=False).run()
    head0 = [ret for step, ret in results["curves"][next(iter(results["curves"]))] if step > cfg.steps]
    assert len(head0) >= 3 and len(set(head0)) == 1, head0


def _trunk_moved(bags, run_dir, method: str) -> tuple[float, dict]:
    """How far the trunk moved over task 1, squared (relative to its weights after task 0), and the run's last checkpoint."""
    cfg = _cfg(method, steps=200, eval_interval=200)
    cfg = dataclasses.replace(cfg, baselines=dataclasses.replace(cfg.baselines, ewc_samples=128))
    ContinualLearner(bags, run_dir, cfg, progress=False).run()
    a = MultiHeadPolicy.from_checkpoint_state(load_checkpoint(run_dir / "checkpoints" / "task0-phase3.pt")["policy"])
    last = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
    b = MultiHeadPolicy.from_checkpoint_state(last["policy"])
    return relative_drift(a.trunk, b.trunk) ** 2, last


def test_relative_drift_is_the_distance_over_the_norm_before():
    before = torch.nn.Linear(3, 2)
    with torch.no_grad():
        before.weight.fill_(1.0)
        before.bias.fill_(0.0)
    after = torch.nn.Linear(3, 2)
    with torch.no_grad():
        after.weight.copy_(before.weight)
        after.bias.copy_(torch.tensor([3.0, 4.0]))
    assert relative_drift(before, after) == pytest.approx(5.0 / 6.0 ** 0.5)
    assert relative_drift(before, before) == 0.0


def test_ewc_holds_the_trunk_closer_than_finetune(bags, tmp_path):
    moved = {method: _trunk_moved(bags, tmp_path / method, method)[0] for method in ("ewc", "finetune")}
    assert moved["ewc"] < 0.5 * moved["finetune"], moved


def test_anchored_variant_replays_ss_rl_buffers_and_holds_the_trunk_closer(bags, tmp_path):
    """ss-rl-anchored keeps SS-RL's buffer of task 0 and adds EWC's penalty: its trunk moves less than SS-RL's."""
    (plain, plain_ck), (anchored, anchored_ck) = (_trunk_moved(bags, tmp_path / m, m) for m in ("ss-rl", "ss-rl-anchored"))
    assert anchored < 0.5 * plain, (anchored, plain)
    assert torch.equal(anchored_ck["buffers"]["0"]["obs"], plain_ck["buffers"]["0"]["obs"]), "same selection as SS-RL"
    assert set(anchored_ck["method_state"]) >= {"fisher", "anchor", "mbts"}, "the checkpoint keeps the anchor for resuming"


def test_ownpath_variant_keeps_half_of_ss_rl_buffer_and_adds_the_heads_model_states(bags, tmp_path):
    """ss-rl-ownpath: B_0 holds as many states as SS-RL's; half of them are SS-RL's (the same selection), the others
    are no state of D_0 (the head's model rollouts) and lie near the data; a run stopped after phase 2 (the dynamics
    model in its checkpoint) resumes to the same buffer."""
    from ssrl_core.bag import load_task_folder

    buffers = {}
    for m in ("ss-rl", "ss-rl-ownpath"):
        ContinualLearner(bags, tmp_path / m, _cfg(m), progress=False).run()
        buffers[m] = load_checkpoint(tmp_path / m / "checkpoints" / "task0-phase3.pt")["buffers"]["0"]["obs"].numpy()
    plain, own = buffers["ss-rl"], buffers["ss-rl-ownpath"]
    assert own.shape == plain.shape
    data = load_task_folder(bags)[1][0].obs
    in_plain = (own[:, None, :] == plain[None, :, :]).all(-1).any(1)
    in_data = (own[:, None, :] == data[None, :, :]).all(-1).any(1)
    assert 0.45 < in_plain.mean() < 0.6, in_plain.mean()
    assert not in_data[~in_plain].any(), "model states are not dataset states"
    z = (own[~in_plain] - data.mean(0)) / data.std(0)
    assert np.isfinite(z).all() and np.abs(z).mean() < 5.0, np.abs(z).mean()
    count = []
    stopping = ContinualLearner(bags, tmp_path / "resumed", _cfg("ss-rl-ownpath"), progress=False,
                                should_stop=lambda: len(count) >= 2,
                                on_event=lambda k, i: count.append(k) if k == "checkpoint" else None)
    assert stopping.run() == {"stopped": True}
    ck = load_checkpoint(tmp_path / "resumed" / "checkpoints" / "latest.pt")
    assert ck["progress"] == {"task": 0, "phase": 2} and ck["method_state"]["ownpath"] is not None
    ContinualLearner(bags, tmp_path / "resumed", _cfg("ss-rl-ownpath"), progress=False).run()
    resumed = load_checkpoint(tmp_path / "resumed" / "checkpoints" / "task0-phase3.pt")["buffers"]["0"]["obs"].numpy()
    assert np.array_equal(resumed, own)


@pytest.mark.parametrize("method", ["dgr", "t-dgr", "cril"])
def test_generators_draw_states_like_the_data(method, bags, tmp_path):
    cfg = dataclasses.replace(_cfg(method), baselines=dataclasses.replace(_cfg(method).baselines, generator_updates=300))
    learner = ContinualLearner(bags, tmp_path / "run", cfg, progress=False)
    learner.run()
    policy = MultiHeadPolicy.from_checkpoint_state(load_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt")["policy"])
    states = learner.method.generate(0, 256, policy, torch.Generator().manual_seed(0))
    assert states.shape == (256, 17) and torch.isfinite(states).all()
    # The synthetic task-0 states are N(0, 1) per dimension once normalised.
    assert float(states.mean(0).abs().mean()) < 0.5 and 0.2 < float(states.std(0).mean()) < 2.0


def test_make_method_rejects_unknown():
    with pytest.raises(KeyError):
        make_method(dataclasses.replace(LearnConfig(), method="nope"), 17, 6)


def test_checkpoints_are_verified_and_resume_falls_back_to_an_intact_one(bags, tmp_path):
    import shutil

    from ssrl_core.checkpoint import digest

    cfg = _cfg("finetune")
    full = ContinualLearner(bags, tmp_path / "full", cfg, progress=False).run()
    ck_dir = tmp_path / "full" / "checkpoints"
    ck = load_checkpoint(ck_dir / "latest.pt")
    # A changed weight that torch itself loads without complaint is refused by its digest.
    raw = torch.load(ck_dir / "latest.pt", weights_only=True)
    raw["policy"]["weights"]["trunk.0.weight"][0, 0] += 1e-3
    torch.save(raw, tmp_path / "tampered.pt")
    with pytest.raises(ValueError, match="damaged"):
        load_checkpoint(tmp_path / "tampered.pt")
    assert digest(ck) != digest({**ck, "progress": {"task": 0, "phase": 0}})
    # A truncated latest.pt: the run resumes from the newest intact phase checkpoint, same results.
    shutil.copytree(tmp_path / "full", tmp_path / "cut")
    (tmp_path / "cut" / "checkpoints" / "task1-phase3.pt").unlink()
    latest = tmp_path / "cut" / "checkpoints" / "latest.pt"
    latest.write_bytes(latest.read_bytes()[:2000])
    resumed = ContinualLearner(bags, tmp_path / "cut", cfg, progress=False).run()
    assert resumed["matrix"] == full["matrix"]


def test_jitter_variant_keeps_ss_rl_buffer_and_holds_old_heads_around_it(bags, tmp_path):
    """ss-rl-jitter: the same B_0 as SS-RL; σ_0 = (mean distance from a D_0 state to its nearest B_0 state) / √d;
    over task 1, head 0 changes less on states jittered around B_0 than SS-RL's head 0 does."""
    from ssrl_core.bag import load_task_folder

    runs = {}
    for m in ("ss-rl", "ss-rl-jitter"):
        ContinualLearner(bags, tmp_path / m, _cfg(m, steps=300, eval_interval=300), progress=False).run()
        runs[m] = [load_checkpoint(tmp_path / m / "checkpoints" / f) for f in ("task0-phase3.pt", "latest.pt")]
    (plain0, _), (jit0, jit_end) = runs["ss-rl"], runs["ss-rl-jitter"]
    assert torch.equal(plain0["buffers"]["0"]["obs"], jit0["buffers"]["0"]["obs"]), "same selection as SS-RL"
    head0 = MultiHeadPolicy.from_checkpoint_state(jit0["policy"])
    kept = jit_end["method_state"]["jitter"]["0"]
    states = head0.normalizers[0](jit0["buffers"]["0"]["obs"].numpy())
    data = head0.normalizers[0](load_task_folder(bags)[1][0].obs)
    nearest = np.sqrt(((data[:, None, :] - states[None, :, :]) ** 2).sum(-1)).min(1).mean()
    assert kept["sigma"] == pytest.approx(nearest / np.sqrt(states.shape[1]), rel=1e-3)  # cdist computes in float32
    rng = np.random.default_rng(0)
    probe = torch.from_numpy((states[rng.integers(len(states), size=2000)]
                              + kept["sigma"] * rng.standard_normal((2000, states.shape[1]))).astype(np.float32))
    with torch.no_grad():
        moved = {m: float(((MultiHeadPolicy.from_checkpoint_state(end["policy"])(probe, 0)
                            - MultiHeadPolicy.from_checkpoint_state(start["policy"])(probe, 0)) ** 2).mean())
                 for m, (start, end) in runs.items()}
    assert moved["ss-rl-jitter"] < 0.7 * moved["ss-rl"], moved


def test_pathhold_variant_keeps_ss_rl_buffer_and_holds_old_heads_on_their_model_paths(bags, tmp_path):
    """ss-rl-pathhold: the same B_0 as SS-RL, a one-step model kept per task; over task 1, head 0 changes less on the
    states its own actions reach from B_0 through task 0's model than SS-RL's head 0 does, and those states are not
    B_0's."""
    from ssrl_core.baselines.cril import dynamics_from_state, model_rollout

    runs = {}
    for m in ("ss-rl", "ss-rl-pathhold"):
        ContinualLearner(bags, tmp_path / m, _cfg(m, steps=300, eval_interval=300), progress=False).run()
        runs[m] = [load_checkpoint(tmp_path / m / "checkpoints" / f) for f in ("task0-phase3.pt", "latest.pt")]
    (plain0, _), (held0, held_end) = runs["ss-rl"], runs["ss-rl-pathhold"]
    assert torch.equal(plain0["buffers"]["0"]["obs"], held0["buffers"]["0"]["obs"]), "same selection as SS-RL"
    models = held_end["method_state"]["pathhold"]
    assert set(models) == {"0", "1"}
    cfg = _cfg("ss-rl-pathhold")
    model = dynamics_from_state(models["0"], cfg.baselines.generator_hidden, "cpu")
    head0 = MultiHeadPolicy.from_checkpoint_state(held0["policy"])
    starts = torch.from_numpy(head0.normalizers[0](held0["buffers"]["0"]["obs"].numpy()))
    reached, _ = model_rollout(model, lambda s: head0(s, 0), starts, cfg.baselines.cril_rollout)
    probe = reached.reshape(-1, starts.shape[1])
    assert torch.isfinite(probe).all()
    assert float(torch.cdist(probe, starts).min(1).values.mean()) > 1e-3, "the model's states are not B_0's"
    with torch.no_grad():
        moved = {m: float(((MultiHeadPolicy.from_checkpoint_state(end["policy"])(probe, 0)
                            - MultiHeadPolicy.from_checkpoint_state(start["policy"])(probe, 0)) ** 2).mean())
                 for m, (start, end) in runs.items()}
    assert moved["ss-rl-pathhold"] < 0.7 * moved["ss-rl"], moved


def test_jitter_without_stitching_keeps_no_mbts_buffer_and_its_own_sigma(bags, tmp_path):
    """ss-rl-jitter-no-mbts: B_0 is w/o MBTS's (PCA selection on D_0, no stitching models fitted, no
    stitching events) and σ_0 is kept as ss-rl-jitter keeps it."""
    runs = {}
    for m in ("ss-rl-no-mbts", "ss-rl-jitter-no-mbts"):
        res = ContinualLearner(bags, tmp_path / m, _cfg(m), progress=False).run()
        runs[m] = (res, load_checkpoint(tmp_path / m / "checkpoints" / "task0-phase3.pt"),
                   load_checkpoint(tmp_path / m / "checkpoints" / "latest.pt"))
    (_, plain0, _), (res, jit0, jit_end) = runs["ss-rl-no-mbts"], runs["ss-rl-jitter-no-mbts"]
    assert torch.equal(plain0["buffers"]["0"]["obs"], jit0["buffers"]["0"]["obs"]), "same selection as w/o MBTS"
    assert not any("events" in v for v in res["stitching"].values()), res["stitching"]
    assert jit_end["method_state"]["mbts"] is None
    assert jit_end["method_state"]["jitter"]["0"]["sigma"] > 0


def test_jitter_mix_variant_is_jitter_with_a_heavier_hold(bags, tmp_path):
    """ss-rl-jitter-mix: task 0 is ss-rl-jitter's to the bit (no earlier task, nothing to hold: same B_0, σ_0 and
    head 0); over task 1, weighted (1 − r) · Eq. (13) + r · hold, head 0 changes less on states jittered around B_0
    than under ss-rl-jitter's Eq. (13) + λ_r · hold."""
    runs = {}
    for m in ("ss-rl-jitter", "ss-rl-jitter-mix"):
        ContinualLearner(bags, tmp_path / m, _cfg(m, steps=300, eval_interval=300), progress=False).run()
        runs[m] = [load_checkpoint(tmp_path / m / "checkpoints" / f) for f in ("task0-phase3.pt", "latest.pt")]
    (jit0, jit_end), (mix0, mix_end) = runs["ss-rl-jitter"], runs["ss-rl-jitter-mix"]
    assert torch.equal(jit0["buffers"]["0"]["obs"], mix0["buffers"]["0"]["obs"])
    assert jit0["policy"]["weights"].keys() == mix0["policy"]["weights"].keys()
    assert all(torch.equal(v, mix0["policy"]["weights"][k]) for k, v in jit0["policy"]["weights"].items())
    assert mix_end["method_state"]["jitter"] == jit_end["method_state"]["jitter"]
    head0 = MultiHeadPolicy.from_checkpoint_state(mix0["policy"])
    states = head0.normalizers[0](mix0["buffers"]["0"]["obs"].numpy())
    sigma = mix_end["method_state"]["jitter"]["0"]["sigma"]
    rng = np.random.default_rng(1)
    probe = torch.from_numpy((states[rng.integers(len(states), size=2000)]
                              + sigma * rng.standard_normal((2000, states.shape[1]))).astype(np.float32))
    with torch.no_grad():
        moved = {m: float(((MultiHeadPolicy.from_checkpoint_state(end["policy"])(probe, 0)
                            - MultiHeadPolicy.from_checkpoint_state(start["policy"])(probe, 0)) ** 2).mean())
                 for m, (start, end) in runs.items()}
    assert moved["ss-rl-jitter-mix"] < 0.7 * moved["ss-rl-jitter"], moved


def test_vaehold_variant_keeps_ss_rl_buffer_and_holds_old_heads_on_generated_states(bags, tmp_path):
    """ss-rl-vaehold: the same B_0 as SS-RL, a VAE of D_0's states kept per task (saved and loaded whole); over task 1,
    head 0 changes less on states that VAE draws than SS-RL's head 0 does, and those states are not B_0's."""
    from ssrl_core.baselines import make_method

    runs = {}
    for m in ("ss-rl", "ss-rl-vaehold"):
        ContinualLearner(bags, tmp_path / m, _cfg(m, steps=300, eval_interval=300), progress=False).run()
        runs[m] = [load_checkpoint(tmp_path / m / "checkpoints" / f) for f in ("task0-phase3.pt", "latest.pt")]
    (plain0, _), (held0, held_end) = runs["ss-rl"], runs["ss-rl-vaehold"]
    assert torch.equal(plain0["buffers"]["0"]["obs"], held0["buffers"]["0"]["obs"]), "same selection as SS-RL"
    assert set(held_end["method_state"]["vaehold"]) == {"0", "1"}
    cfg = _cfg("ss-rl-vaehold")
    head0 = MultiHeadPolicy.from_checkpoint_state(held0["policy"])
    method = make_method(cfg, head0.obs_dim, head0.act_dim)
    method.load_state(held_end["method_state"])
    probe = method.vaes[0].sample(2000, torch.Generator().manual_seed(3))
    assert torch.isfinite(probe).all() and float(probe.std(0).mean()) > 0.05, "the VAE draws spread states"
    starts = torch.from_numpy(head0.normalizers[0](held0["buffers"]["0"]["obs"].numpy()))
    assert float(torch.cdist(probe, starts).min(1).values.mean()) > 1e-3, "the VAE's states are not B_0's"
    with torch.no_grad():
        moved = {m: float(((MultiHeadPolicy.from_checkpoint_state(end["policy"])(probe, 0)
                            - MultiHeadPolicy.from_checkpoint_state(start["policy"])(probe, 0)) ** 2).mean())
                 for m, (start, end) in runs.items()}
    assert moved["ss-rl-vaehold"] < 0.7 * moved["ss-rl"], moved


def test_simhold_diagnostic_holds_old_heads_on_their_own_simulator_paths(bags, tmp_path):
    """ss-rl-simhold: the same B_0 as SS-RL; its pool is the states head 0 visits itself in MuJoCo (from resets no
    evaluation uses), drawn from π before the task; over task 1 head 0 changes less on its own path than SS-RL's does,
    and less again under ss-rl-simhold-mix (the same hold at DGR's weight), whose task 0 is ss-rl-simhold's to the bit."""
    from ssrl_core.baselines.replay import sim_pool_seed
    from ssrl_core.continual import _phase_seed
    from ssrl_core.evaluate import visited_states

    runs = {}
    for m in ("ss-rl", "ss-rl-simhold", "ss-rl-simhold-mix"):
        ContinualLearner(bags, tmp_path / m, _cfg(m, steps=300, eval_interval=300), progress=False).run()
        runs[m] = [load_checkpoint(tmp_path / m / "checkpoints" / f) for f in ("task0-phase3.pt", "latest.pt")]
    (plain0, _), (held0, held_end) = runs["ss-rl"], runs["ss-rl-simhold"]
    assert torch.equal(plain0["buffers"]["0"]["obs"], held0["buffers"]["0"]["obs"]), "same selection as SS-RL"
    assert held_end["method_state"]["simhold"] == {"learned": [0, 1]}
    cfg = _cfg("ss-rl-simhold")
    learner = ContinualLearner(bags, tmp_path / "probe", cfg, progress=False)
    head0 = MultiHeadPolicy.from_checkpoint_state(held0["policy"])
    task0 = learner.sequence[0]
    n = cfg.baselines.generated_pool
    seed = sim_pool_seed(_phase_seed(cfg.seed, 1, 1), 0)  # head 0's pool when task 1 starts
    path = visited_states(head0.numpy_head(0), task0, n, seed, cfg.max_episode_steps)
    assert path.shape == (n, head0.obs_dim) and len(np.unique(path, axis=0)) > n // 2, "the head moves the robot"
    again = visited_states(head0.numpy_head(0), task0, n, seed, cfg.max_episode_steps)
    assert np.array_equal(path, again), "seeded resets give the same path"
    evaluated = visited_states(head0.numpy_head(0), task0, n, cfg.seed * 1000, cfg.max_episode_steps)
    assert not np.array_equal(path, evaluated), "the pool's resets are not the evaluation's"
    probe = torch.from_numpy(head0.normalizers[0](path))
    with torch.no_grad():
        moved = {m: float(((MultiHeadPolicy.from_checkpoint_state(end["policy"])(probe, 0)
                            - MultiHeadPolicy.from_checkpoint_state(start["policy"])(probe, 0)) ** 2).mean())
                 for m, (start, end) in runs.items()}
    assert moved["ss-rl-simhold"] < 0.7 * moved["ss-rl"], moved
    assert moved["ss-rl-simhold-mix"] < 0.7 * moved["ss-rl-simhold"], moved
    mix0 = runs["ss-rl-simhold-mix"][0]["policy"]["weights"]
    assert all(torch.equal(v, mix0[k]) for k, v in held0["policy"]["weights"].items()), "task 0 has nothing to hold"
