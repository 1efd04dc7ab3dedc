"""Folded inference weights of layers that read or write a symmetric matrix, against the unfolded layer."""

import pytest
import torch

from osdbench.method.system import OSDSystem
from osdbench.plumbing.config import compose
from osdbench.speed import symmetric_fold as sf


def _symmetric(b, n, g):
    a = torch.randn(b, n, n, generator=g, dtype=torch.float64)
    return a + a.transpose(-1, -2)


def test_triangle_indices_hand_worked():
    upper, lower, full = sf.triangle_indices(3)
    # pairs (0,0) (0,1) (0,2) (1,1) (1,2) (2,2) in row-major vec order
    assert upper.tolist() == [0, 1, 2, 4, 5, 8]
    assert lower.tolist() == [0, 3, 6, 4, 7, 8]
    assert full.tolist() == [0, 1, 2, 1, 3, 4, 2, 4, 5]


def test_folded_input_columns_equal_the_full_product():
    g = torch.Generator().manual_seed(0)
    w = torch.randn(5, 16, generator=g, dtype=torch.float64)
    s = _symmetric(3, 4, g)
    full = s.flatten(1) @ w.T
    folded = sf.upper_triangle(s) @ sf.fold_input_columns(w, 4).T
    assert torch.allclose(folded, full, atol=1e-12)


def _net_with_random_heads(inertia_bias=True, hidden=16):
    from osdbench.method.model import OSDNet

    torch.manual_seed(4)
    net = OSDNet(30, hidden=hidden, n_layers=2, feed_mass_matrix=False, inertia_bias=inertia_bias,
                 inertia_bias_scale=0.01, total_mass=69.89, rest_jacobian=None).double()
    with torch.no_grad():  # the heads' small inits (1e-3, 1e-2) would hide a wrong row: make every one matter
        for p in net.parameters():
            p.normal_()
    return net


@pytest.mark.parametrize("inertia_bias", [True, False])
def test_fused_heads_equal_the_layers(inertia_bias):
    """The stacked inference heads (osdbench/speed/fused_heads.py) against the layers themselves, every output:
    the inertia bias against ``scale (base + base^T)`` of the full 66 x 66 head."""
    net = _net_with_random_heads(inertia_bias)
    g = torch.Generator().manual_seed(5)
    x = torch.randn(3, 30, generator=g, dtype=torch.float64)
    feet = torch.randn(3, 36, generator=g, dtype=torch.float64)
    with torch.enable_grad():
        ref = net(x, feet)
    with torch.no_grad():
        ours = net(x, feet)
    assert set(ours) == set(ref)
    for key, value in ref.items():
        if value is None:
            assert ours[key] is None, key
            continue
        assert ours[key].shape == value.shape, key
        assert torch.allclose(ours[key], value, rtol=1e-10, atol=1e-10), key
    if inertia_bias:  # hand check of the symmetrised output against the head's own product
        base = net.inertia_head(ref["embedding"]).view(3, 66, 66)
        assert torch.allclose(ours["m_bias"], net.inertia_bias_scale * (base + base.transpose(-1, -2)), atol=1e-10)


def test_fused_heads_follow_in_place_weight_updates():
    net = _net_with_random_heads()
    g = torch.Generator().manual_seed(6)
    x, feet = torch.randn(2, 30, generator=g, dtype=torch.float64), torch.randn(2, 36, generator=g, dtype=torch.float64)
    with torch.no_grad():
        net(x, feet)
        net.force_head[2].weight.mul_(3.0)
        net.pd_head.bias.add_(1.0)
        ours = net(x, feet)
    with torch.enable_grad():
        ref = net(x, feet)
    for key in ("force", "raw_gains", "contact_logit"):
        assert torch.allclose(ours[key], ref[key], atol=1e-10), key


def test_tail_cache_follows_in_place_weight_updates():
    """An optimizer step changes the weight in place: the next inference must use the new values."""
    g = torch.Generator().manual_seed(2)
    layer = torch.nn.Linear(3 + 16, 4).double()
    tail = sf.SymmetricTail(4)
    x = torch.randn(2, 3, generator=g, dtype=torch.float64)
    s = _symmetric(2, 4, g)
    with torch.no_grad():
        tail(layer, x, s)
        layer.weight.mul_(2.0)
        ours = tail(layer, x, s)
        ref = layer(torch.cat([x, s.flatten(1)], -1))
    assert torch.allclose(ours, ref, atol=1e-12)


@pytest.mark.parametrize("feed", [True, False])
def test_system_rollout_without_autograd_equals_the_autograd_one(feed):
    """The folded path (no autograd: tracker, evaluation) gives the training path's outputs."""
    torch.manual_seed(0)
    # (our heads and projected gain: the folded paths are theirs; the authors' network has none)
    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias",
                                            "model.heads=ours", "filter.architecture=projected",
                                            f"model.feed_mass_matrix={str(feed).lower()}"])).double().eval()
    with torch.no_grad():  # the inertia head's near-zero init would hide a wrong fold: make it matter
        system.net.inertia_head.weight.normal_()
    g = torch.Generator().manual_seed(3)
    obs = torch.zeros(2, 6, 67, dtype=torch.float64)
    obs[..., 66], obs[..., 2] = 1.0, 0.9
    obs[..., 6:66] = 0.2 * torch.randn(2, 6, 60, generator=g, dtype=torch.float64)
    with torch.enable_grad():
        ref = system.rollout(obs)
    with torch.no_grad():
        ours = system.rollout(obs)
    for key in ("q", "qdd", "contact_logit"):
        assert torch.allclose(ours[key], ref[key], rtol=1e-9, atol=1e-9), key
