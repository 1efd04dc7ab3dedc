"""The networks' inputs (osdbench/core/features.py) against the authors' sizes and hand-built cases."""

import torch

from osdbench.core import features, state
from osdbench.method.system import OSDSystem
from osdbench.plumbing.config import compose


def test_authors_state_vector_has_the_authors_size():
    # main.py: OSDNet(in_dim=349); the trunk adds M (66^2), the GRU 4 x 67 differences on top
    assert features.state_vector_dim("authors") == 349
    assert features.gain_input_dim("authors", 349) == 349 + 268
    assert features.state_vector_dim("compact") == 200


def test_authors_gain_input_reads_last_frames_innovation():
    b = 3
    q = state.identity_q(b, dtype=torch.float64)
    obs = q.clone()
    obs[:, state.ROOT_POS] = torch.tensor([0.1, 0.0, 0.0], dtype=torch.float64)
    x = features.state_vector("authors", q, torch.zeros(b, 66, dtype=torch.float64), obs,
                              torch.zeros(b, 26, 3, dtype=torch.float64), torch.zeros(b, 2, dtype=torch.float64),
                              torch.zeros(b, 3, dtype=torch.float64))
    now_diff, now_innov = features.observation_differences("authors", obs, q, q)
    last = torch.full((b, 67), 7.0, dtype=torch.float64)
    g = features.gain_input("authors", x, q, q, q, q, now_diff, now_innov, last, last)
    assert g.shape == (b, 349 + 268)
    # the two observation features are last frame's, not this frame's
    assert torch.equal(g[:, 349:349 + 134], torch.full((b, 134), 7.0, dtype=torch.float64))
    # this frame's observation reaches the GRU through the state vector (pose error: 0.1 m in x)
    err = x[:, 78 + 67 + 66 + 67: 78 + 67 + 66 + 67 + 66]
    assert torch.allclose(err[:, 0], torch.full((b,), 0.1, dtype=torch.float64))
    # zero motion in the product form: the w slot of the evolution difference is 1
    assert torch.allclose(g[:, -67 - 1], torch.ones(b, dtype=torch.float64))


def test_both_forms_build_and_step(smoke_windows):
    obs = torch.as_tensor(smoke_windows[:2, :6]).float()
    for over in (["model.state_input=authors", "model.gain_input=authors", "model.innovation=product"],
                 ["model.state_input=compact", "model.gain_input=compact", "model.innovation=linear",
                  "model.heads=ours"],
                 ["model.state_input=compact", "model.gain_input=authors", "model.innovation=product",
                  "model.heads=ours"],
                 ["model.state_input=authors", "model.gain_input=authors", "model.heads=ours",
                  "filter.architecture=projected"]):
        cfg = compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias", *over])
        sysm = OSDSystem.from_config(cfg).eval()
        with torch.no_grad():
            out = sysm.rollout(obs)
        assert out["q"].shape == obs.shape and torch.isfinite(out["q"]).all(), over


def test_difference_sizes_are_log_magnitudes_without_w():
    """log(|d| + 1e-3) of the 66 non-w values of each difference, hand-worked; a sign flip gives the same size."""
    d = torch.zeros(1, state.Q_DIM)
    d[0, 0], d[0, 10], d[0, state.ROOT_QUAT_W] = 0.1, -0.02, 1.0
    sizes = features.difference_sizes(d, -2 * d)
    assert sizes.shape == (1, features.SIZES)
    assert torch.isclose(sizes[0, 0], torch.log(torch.tensor(0.101)))
    assert torch.isclose(sizes[0, 10], torch.log(torch.tensor(0.021)))      # joint angle 4 (slot 10 of q, of qd too)
    assert torch.isclose(sizes[0, 66 + 10], torch.log(torch.tensor(0.041)))
    assert torch.isclose(sizes[0, 5], torch.log(torch.tensor(1e-3)))        # root quat z: 0; w (1.0) not read
    assert torch.equal(features.difference_sizes(-d, d), features.difference_sizes(d, -d))


def test_gap_length_is_log_one_plus_the_frames_without_an_observation():
    """Hand-worked: 0 frames -> 0, e - 1 frames -> 1; monotone in n."""
    n = torch.tensor([[0.0], [float(torch.e) - 1.0], [7.0]])
    g = features.gap_length(n)
    assert g.shape == (3, features.GAP)
    assert torch.allclose(g[:, 0], torch.tensor([0.0, 1.0, float(torch.log(torch.tensor(8.0)))]))


def test_feet_features_in_the_root_frame_do_not_move_with_the_body():
    """The same stance 3 m further along x and 2 m along y: in the root frame the heads read the same values
    (positions relative to the root horizontally, heights and velocities as they are); in the world frame the
    positions move by the offset."""
    from osdbench.core.features import feet_features

    g = torch.Generator().manual_seed(0)
    feet, prev = (torch.rand(2, 6, 3, generator=g, dtype=torch.float64) for _ in range(2))
    root = torch.rand(2, 3, generator=g, dtype=torch.float64)
    shift = torch.tensor([3.0, 2.0, 0.0], dtype=torch.float64)
    here = feet_features(feet, prev, root, 0.04, "root", None)
    there = feet_features(feet + shift, prev + shift, root + shift, 0.04, "root", None)
    assert torch.allclose(here, there, atol=1e-9)
    heights = here.view(2, 6, 6)[..., 2]
    assert torch.equal(heights, feet[..., 2])  # heights above the ground, not above the root
    world = feet_features(feet + shift, prev + shift, root + shift, 0.04, "world", None).view(2, 6, 6)
    assert torch.allclose(world[..., :3], feet + shift) and torch.allclose(world[..., 3:], (feet - prev) / 0.04)


def test_feet_features_in_a_unit_read_heights_and_steps_in_that_unit():
    """``model.feet_unit`` 0.02 m: a foot point 4 cm up reads 2, a 1 cm step between frames reads 0.5."""
    from osdbench.core.features import feet_features

    feet = torch.zeros(1, 6, 3, dtype=torch.float64)
    feet[0, 0] = torch.tensor([0.10, 0.0, 0.04])
    prev = feet.clone()
    prev[0, 0, 0] -= 0.01
    out = feet_features(feet, prev, torch.zeros(1, 3, dtype=torch.float64), 0.04, "world", 0.02).view(6, 6)
    assert torch.allclose(out[0], torch.tensor([5.0, 0.0, 2.0, 0.5, 0.0, 0.0], dtype=torch.float64))
