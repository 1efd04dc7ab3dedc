"""RolloutLinear's deferred weight gradient against plain nn.Linear (the oracle) on a recurrent rollout."""

import copy

import pytest
import torch
from torch import nn

from osdbench.speed.rollout_linear import RolloutLinear


@pytest.fixture(autouse=True)
def _defer_every_layer(monkeypatch):
    """Small test layers would take the plain path: force the deferred one."""
    monkeypatch.setattr(RolloutLinear, "min_deferred_size", 0)


class Recurrent(nn.Module):
    """x_{t+1} = tanh(W2 relu(W1 [x_t, u_t])): the layers are applied at every step of a closed loop."""

    def __init__(self, linear=nn.Linear):
        super().__init__()
        self.l1 = linear(7, 16)
        self.l2 = linear(16, 4, bias=False)

    def forward(self, u):  # u (B, T, 3)
        x = torch.zeros(u.shape[0], 4, dtype=u.dtype)
        out = []
        for t in range(u.shape[1]):
            x = torch.tanh(self.l2(torch.relu(self.l1(torch.cat([x, u[:, t]], -1)))))
            out.append(x)
        return torch.stack(out, 1)


def _pair():
    torch.manual_seed(0)
    ref = Recurrent().double()
    ours = Recurrent(RolloutLinear).double()
    ours.load_state_dict(ref.state_dict())  # same keys, same parameters
    return ref, ours


def test_gradients_equal_plain_linear_over_a_rollout():
    ref, ours = _pair()
    u = torch.randn(5, 12, 3, dtype=torch.float64, requires_grad=True)
    u2 = u.detach().clone().requires_grad_()
    ref(u).square().sum().backward()
    ours(u2).square().sum().backward()
    for (name, p), q in zip(ref.named_parameters(), ours.parameters()):
        assert q.grad is not None, name
        assert torch.allclose(p.grad, q.grad, rtol=1e-10, atol=1e-12), name
    assert torch.allclose(u.grad, u2.grad, rtol=1e-10, atol=1e-12)


def test_gradients_accumulate_across_backward_calls_and_zero_grad():
    ref, ours = _pair()
    for _ in range(2):  # two backward passes without zero_grad: gradients add, like nn.Linear's
        u = torch.randn(3, 6, 3, dtype=torch.float64)
        ref(u).sum().backward()
        ours(u).sum().backward()
    for p, q in zip(ref.parameters(), ours.parameters()):
        assert torch.allclose(p.grad, q.grad, rtol=1e-10, atol=1e-12)
    ours.zero_grad()
    ours(torch.randn(2, 3, 3, dtype=torch.float64)).sum().backward()
    assert all(torch.isfinite(q.grad).all() for q in ours.parameters())


def test_frozen_and_no_grad_behave_like_linear():
    ref, ours = _pair()
    u = torch.randn(2, 4, 3, dtype=torch.float64)
    with torch.no_grad():
        assert torch.equal(ref(u), ours(u))
    frozen = copy.deepcopy(ours)
    frozen.l1.weight.requires_grad_(False)
    frozen(u).sum().backward()
    assert frozen.l1.weight.grad is None and frozen.l1.bias.grad is not None


class PlainLinear(nn.Linear):
    """The oracle: nn.Linear on the concatenated input, plain autograd."""

    def forward(self, x, constant_tail=None):
        return super().forward(x if constant_tail is None else torch.cat([x, constant_tail], -1))


@pytest.mark.parametrize("steps", [1, 3])
def test_training_step_of_the_system_matches_nn_linear(steps):
    """The whole OSDCap loss: gradients with RolloutLinear == with every layer swapped back to nn.Linear."""
    from osdbench.plumbing.config import compose
    from osdbench.training.lightning_module import OSDModule

    torch.manual_seed(0)
    module = OSDModule(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias",
                                "model.feed_mass_matrix=true"])).double()
    plain = copy.deepcopy(module)
    for parent in list(plain.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, RolloutLinear):
                lin = PlainLinear(child.in_features, child.out_features, bias=child.bias is not None).double()
                lin.load_state_dict(child.state_dict())
                setattr(parent, name, lin)
    assert not any(isinstance(m, RolloutLinear) for m in plain.modules())
    assert any(isinstance(m, RolloutLinear) for m in module.modules())
    g = torch.Generator().manual_seed(1)
    q = torch.zeros(4, steps + 4, 67, dtype=torch.float64)
    q[..., 66], q[..., 2] = 1.0, 0.85
    q[..., 6:66] = 0.1 * torch.randn(4, steps + 4, 60, generator=g, dtype=torch.float64)
    batch = {"q": q, "observation": q + 0.01 * torch.randn(q.shape, generator=g, dtype=torch.float64),
             "keypoints": module.system.fk(q).detach(), "contacts": torch.ones(4, steps + 4, 2, dtype=torch.float64)}
    for m in (module, plain):
        torch.manual_seed(2)  # the same dropout masks and training noise for both (the layers draw none)
        m._loss(batch)[0].backward()
    for (name, p), (_, r) in zip(module.named_parameters(), plain.named_parameters()):
        if r.grad is None:
            assert p.grad is None or not p.grad.any(), name
            continue
        assert torch.allclose(p.grad, r.grad, rtol=1e-8, atol=1e-10), name


def test_constant_tail_equals_linear_on_the_concatenation():
    torch.manual_seed(0)
    ours = RolloutLinear(5 + 9, 6).double()
    ref = nn.Linear(5 + 9, 6).double()
    ref.load_state_dict(ours.state_dict())
    x = torch.randn(4, 5, dtype=torch.float64, requires_grad=True)
    x2 = x.detach().clone().requires_grad_()
    tail = torch.randn(4, 9, dtype=torch.float64)
    ref(torch.cat([x, tail], -1)).square().sum().backward()
    ours(x2, tail).square().sum().backward()
    assert torch.allclose(x.grad, x2.grad) and torch.allclose(ref.weight.grad, ours.weight.grad)
    assert torch.allclose(ref.bias.grad, ours.bias.grad)


def _standing_observations(seed: int) -> torch.Tensor:
    """(3, 8, 67): upright at 0.85 m, identity root rotation, small random joint angles."""
    obs = torch.zeros(3, 8, 67)
    obs[..., 66], obs[..., 2] = 1.0, 0.85
    obs[..., 6:66] = 0.1 * torch.randn(3, 8, 60, generator=torch.Generator().manual_seed(seed))
    return obs


@pytest.mark.slow
def test_compiled_step_equals_eager():
    """compile=true (torch.compile of the loop step) gives the eager outputs up to float32 rounding."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    obs = _standing_observations(seed=0)
    outs = []
    for compiled in ("false", "true"):
        torch.manual_seed(0)
        system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", f"compile={compiled}"])).eval()
        with torch.no_grad():
            outs.append(system.rollout(obs)["q"])
    assert torch.allclose(outs[0], outs[1], atol=1e-5)


@pytest.mark.slow
def test_compiled_training_gradients_equal_eager():
    """compile=true in training (autograd through the compiled step, Pinocchio's priors as graph breaks):
    the backward runs (a heap corruption once did) and gives the eager gradients up to float32 rounding."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    obs = _standing_observations(seed=1)
    grads = []
    for compiled in ("false", "true"):
        torch.manual_seed(0)
        system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias",
                                    "model.observation_noise=0", "filter.dropout=0.0",
                                    f"compile={compiled}"])).train()
        for _ in range(2):  # twice: the second call reuses the compiled graphs
            system.zero_grad()
            out = system.rollout(obs)
            (out["q"].square().sum() + out["qdd"].square().mean()).backward()
        grads.append(torch.cat([p.grad.flatten() for p in system.parameters() if p.grad is not None]))
    assert torch.isfinite(grads[1]).all()
    assert torch.allclose(grads[0], grads[1], rtol=1e-3, atol=1e-4 * grads[0].abs().max())
