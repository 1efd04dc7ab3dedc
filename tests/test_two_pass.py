"""``osdbench.method.two_pass``: the forward and backward passes met halfway (refine's offline smoother)."""

import math

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from osdbench.core import state
from osdbench.method import two_pass


def test_midpoint_is_halfway_in_position_angles_and_rotation():
    """Hand-worked: roots at (0, 0, 0) and (2, 4, -1), yaws 0 and 1 rad, a joint angle 0.2 and 0.6 -> root
    (1, 2, -0.5), yaw 0.5 rad (quaternion z = sin 0.25, w = cos 0.25), angle 0.4; the same either way round."""
    a, b = state.identity_q(1), state.identity_q(1)
    b[0, state.ROOT_POS] = torch.tensor([2.0, 4.0, -1.0], dtype=b.dtype)
    b = state.with_root_quat(b, torch.tensor([[0.0, 0.0, math.sin(0.5), math.cos(0.5)]], dtype=b.dtype))
    a[0, 10], b[0, 10] = 0.2, 0.6
    mid = state.midpoint(a, b)
    assert torch.allclose(mid[0, state.ROOT_POS], torch.tensor([1.0, 2.0, -0.5], dtype=b.dtype))
    assert torch.allclose(state.root_quat(mid)[0],
                          torch.tensor([0.0, 0.0, math.sin(0.25), math.cos(0.25)], dtype=b.dtype))
    assert mid[0, 10].item() == pytest.approx(0.4)
    assert torch.allclose(state.midpoint(b, a), mid, atol=1e-12)


def test_the_reversed_input_holds_missing_frames_in_its_own_order():
    """Root x 0 ... 4, frame 3 missing (forward it holds frame 2's 2.0): played backward it is frame 1 of
    [4, ?, 2, 1, 0] and holds what came before it in that order, 4.0."""
    obs = state.identity_q(1, 5)
    obs[0, :, 0] = torch.tensor([0.0, 1.0, 2.0, 2.0, 4.0], dtype=obs.dtype)  # frame 3 holds frame 2 (forward)
    valid = torch.tensor([[1.0, 1.0, 1.0, 0.0, 1.0]])
    rev, rev_valid = two_pass.reversed_in_time(obs, valid)
    assert rev[0, :, 0].tolist() == [4.0, 4.0, 2.0, 1.0, 0.0] and rev_valid[0].tolist() == [1.0, 0.0, 1.0, 1.0, 1.0]
    same, none = two_pass.reversed_in_time(obs, None)
    assert none is None and torch.equal(same, obs.flip(1))


def _row(tmp_path, *overrides):
    from osdbench.jobs.refine import load_row
    from osdbench.plumbing import outputs
    from osdbench.plumbing.config import compose

    outputs.write_text(tmp_path / "config.yaml", OmegaConf.to_yaml(compose(list(overrides))))
    return load_row(tmp_path)[0]


def test_two_passes_cancel_a_causal_filters_lag(tmp_path):
    """A causal low-pass (the One-Euro row, no physics) trails a ramp; run backward it leads by as much, so the
    midpoint of the two is the ramp itself away from the ends, where one pass is ~its lag off."""
    system = _row(tmp_path, "filter=one_euro", "dynamics=none")
    t = torch.arange(100, dtype=torch.float32)
    obs = state.identity_q(1, 100, dtype=torch.float32)
    obs[0, :, 0] = 0.02 * t  # root x at 0.5 m/s (25 Hz)
    obs[0, :, 10] = 0.01 * t  # a joint angle at 0.25 rad/s
    with torch.no_grad():
        one = two_pass.rollout(system, obs, passes=1)
        two = two_pass.rollout(system, obs, passes=2)
        assert torch.equal(one, system.rollout(obs)["q"])
    inner = slice(30, 70)
    for k in (0, 10):
        lag = (obs[0, inner, k] - one[0, inner, k]).abs().mean()
        assert lag > 1e-3  # the forward pass trails the ramp
        assert (obs[0, inner, k] - two[0, inner, k]).abs().max() < 0.02 * lag
    with pytest.raises(ValueError, match="passes must be one of 1, 2"):
        two_pass.rollout(system, obs, passes=3)


def test_two_passes_batched_equal_the_passes_run_apart(tmp_path, smoke_windows):
    """The forward and backward passes run as one batch (speed) give what the two run one after the other
    give: the forward rollout met with the backward one (``met_with_backward``), missing frames included."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    torch.manual_seed(0)
    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias"])).eval()
    obs = smoke_windows[:2, :30]
    valid = torch.ones(2, 30)
    valid[0, 10:14] = 0.0
    valid[1, 25:] = 0.0
    steps = []
    with torch.no_grad():
        batched = two_pass.rollout(system, obs, valid, passes=2, on_frame=lambda *a: steps.append(1))
        forward = system.rollout(obs, valid)["q"]
        apart = two_pass.met_with_backward(system, forward, obs, valid)
    assert torch.allclose(batched, apart, atol=1e-5)
    assert not torch.allclose(batched, forward, atol=1e-3)  # the backward pass does change the output
    assert len(steps) == 2 * 29  # the progress bar counts both passes' steps


def test_refine_runs_two_passes_by_default_and_one_on_request(tmp_path, capsys):
    """refine's default is the two-pass output, ``--passes 1`` the forward pass alone; a third value is refused
    before anything is read."""
    from osdbench.data.synthetic import generate_clip
    from osdbench.jobs import refine

    _row(tmp_path, "filter=one_euro", "dynamics=none")
    q, *_ = generate_clip("walk", np.random.default_rng(1), 1.0, seconds=2.0)
    np.savez(tmp_path / "in.npz", q=q)
    both = refine.refine(tmp_path, tmp_path / "in.npz", tmp_path / "two", fps=50.0)
    fwd = refine.refine(tmp_path, tmp_path / "in.npz", tmp_path / "one", fps=50.0, passes=1)
    assert both["passes"] == 2 and fwd["passes"] == 1
    a, b = np.load(both["npz"])["q"], np.load(fwd["npz"])["q"]
    assert a.shape == b.shape and not np.allclose(a, b)
    with pytest.raises(ValueError, match="--passes must be one of 1, 2"):
        refine.refine(tmp_path, tmp_path / "missing.npz", tmp_path / "x", fps=50.0, passes=3)
    assert refine.main(str(tmp_path), str(tmp_path / "in.npz"), str(tmp_path / "m"), 50.0, "z") == 0
    assert "forward and backward" in capsys.readouterr().out


def test_the_reversed_hold_matches_the_data_schemas_rule():
    """Batched over sequences, the same frames as ``data.schema.held_source`` (the rule's numpy reference), a
    sequence that starts with missing frames included."""
    from osdbench.data.schema import held_source

    valid = torch.tensor([[0.0, 0.0, 1.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 1.0, 1.0, 1.0]])
    obs = state.identity_q(2, 6)
    obs[..., 0] = torch.arange(6, dtype=obs.dtype)
    rev, _ = two_pass.reversed_in_time(obs, valid)
    for b in range(2):
        want = held_source(valid[b].flip(0).numpy())
        assert rev[b, :, 0].tolist() == obs[b].flip(0)[want, 0].tolist()
