"""TD3+BC teacher and the shared save/load check of the learned modules."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from ssrl_core.config import TD3BCConfig
from ssrl_core.networks import Normalizer
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.td3bc import TD3BC


def test_actions_approach_data_where_q_is_flat():
    """A reward that ignores the action gives Q no reason to leave the data: μ converges to the behaviour."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    obs = torch.as_tensor(rng.normal(size=(2000, 4)), dtype=torch.float32)
    act = torch.tanh(obs @ torch.as_tensor(rng.normal(0, 0.8, (4, 2)), dtype=torch.float32))
    one, zero = torch.ones(2000), torch.zeros(2000)
    agent = TD3BC(4, 2, TD3BCConfig(hidden=(64, 64)))
    before = float(((agent.act(obs) - act) ** 2).mean())
    for _ in range(1500):
        i = torch.randint(2000, (128,))
        losses = agent.update(obs[i], act[i], one[i], obs[torch.randint(2000, (128,))], zero[i])
    after = float(((agent.act(obs) - act) ** 2).mean())
    assert after < 0.02 and after < before / 10, (before, after)
    assert np.isfinite(float(losses.critic)) and 0.0 < float(losses.q_mean) < 1.0 / (1 - 0.99), "Q climbs towards r / (1 - γ)"


def _roundtrip(module: torch.nn.Module) -> dict:
    buf = io.BytesIO()
    torch.save(module.state_dict(), buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


@pytest.mark.parametrize("kind", ["td3bc", "policy"])
def test_fit_save_load_same_outputs(kind):
    """Shared algorithm check: fit a few steps, save, load into a fresh module, same outputs."""
    torch.manual_seed(1)
    x = torch.randn(64, 17)
    a = torch.rand(64, 6) * 2 - 1
    if kind == "td3bc":
        model = TD3BC(17, 6, TD3BCConfig(hidden=(32, 32)))
        for _ in range(10):
            model.update(x, a, torch.ones(64), x, torch.zeros(64))
        fresh = TD3BC(17, 6, TD3BCConfig(hidden=(32, 32)))
        fresh.load_state_dict(_roundtrip(model))
        assert torch.equal(model.act(x), fresh.act(x))
    else:
        model = MultiHeadPolicy(17, 6, (32, 32))
        model.add_head(0, Normalizer.fit(x.numpy()))
        model.add_head(3, Normalizer.fit(x.numpy() * 2))
        opt = torch.optim.Adam(model.parameters(), 1e-3)
        for _ in range(10):
            loss = ((model(x, 0) - a) ** 2).mean() + ((model(x, 3) + a) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        buf = io.BytesIO()
        torch.save(model.checkpoint_state(), buf)
        buf.seek(0)
        fresh = MultiHeadPolicy.from_checkpoint_state(torch.load(buf, weights_only=True))
        assert fresh.tasks == [0, 3]
        for head in (0, 3):
            np.testing.assert_array_equal(model.numpy_head(head)(x.numpy()), fresh.numpy_head(head)(x.numpy()))
            norm = model.normalizers[head]
            np.testing.assert_allclose(model.numpy_head(head)(x.numpy()),
                                       model(torch.from_numpy(norm(x.numpy())), head).detach().numpy(), atol=1e-5)
        with pytest.raises(ValueError, match="no head for task 1"):
            model.head(1)


def test_alpha_zero_is_the_full_update_without_critics():
    """α = 0 (behaviour cloning): the fast path leaves the actor exactly where the full update with λ = 0 does."""
    torch.manual_seed(2)
    obs, act = torch.randn(512, 5), torch.rand(512, 3) * 2 - 1
    cfg = TD3BCConfig(hidden=(32, 32), alpha=0.0)
    torch.manual_seed(3)
    fast = TD3BC(5, 3, cfg)
    torch.manual_seed(3)
    full = TD3BC(5, 3, cfg)
    critic_before = [p.clone() for p in fast.critic.parameters()]
    for step in range(40):
        i = torch.arange(step * 12, step * 12 + 64) % 512
        losses = fast.update(obs[i], act[i], torch.ones(64), obs[i], torch.zeros(64))
        full._td3bc_update(obs[i], act[i], torch.ones(64), obs[i], torch.zeros(64))
    for a, b in zip(fast.actor.parameters(), full.actor.parameters()):
        assert torch.equal(a, b)
    assert all(torch.equal(a, b) for a, b in zip(critic_before, fast.critic.parameters())), "critics untouched"
    assert fast.steps == full.steps == 40 and float(losses.bc) > 0 and float(losses.critic) == 0
