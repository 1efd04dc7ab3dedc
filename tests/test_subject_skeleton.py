"""``model.skeleton``: each sequence's own bones in the loop, the loss and the metrics (per-sequence bone log
scales, (B, 26)), against hand-worked bone lengths and the IK module's numpy forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from osdbench.core.skeleton import KEYPOINT_NAMES, KEYPOINT_PARENTS, Skeleton
from osdbench.data.ik import keypoints_of
from osdbench.data.schema import Sequence, bone_log_scale
from osdbench.data.windows import make_windows
from osdbench.simulators.kinematics import ForwardKinematics
from tests.conftest import random_q

KNEE = KEYPOINT_NAMES.index("l_knee")
ANKLE = KEYPOINT_NAMES.index("l_ankle")


def _system(*overrides):
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    return OSDSystem.from_config(compose(["profile=smoke", *overrides])).eval()


def test_a_sequences_log_scale_sets_its_own_bone_and_no_other_sequences(rng):
    """Doubling the left shank of sequence 1 doubles its knee-ankle distance; sequence 0 keeps the average."""
    q = torch.from_numpy(random_q(rng, 2)).float()[:, None].expand(2, 3, -1)  # (B=2, T=3, 67)
    subject = torch.zeros(2, 26)
    subject[1, ANKLE] = np.log(2.0)  # the offset of the ankle from its parent, the knee
    assert KEYPOINT_PARENTS[ANKLE] == KNEE
    kp = ForwardKinematics()(q, subject=subject)
    shank = (kp[:, :, ANKLE] - kp[:, :, KNEE]).norm(dim=-1)
    average = float(np.linalg.norm(Skeleton().offsets[ANKLE]))
    np.testing.assert_allclose(shank[0].numpy(), average, rtol=1e-5)
    np.testing.assert_allclose(shank[1].numpy(), 2 * average, rtol=1e-5)
    # every other bone of sequence 1 is the average's
    ref = ForwardKinematics()(q)
    np.testing.assert_allclose(kp[:, :, :ANKLE].numpy(), ref[:, :, :ANKLE].numpy(), atol=1e-6)
    np.testing.assert_allclose(kp[0].numpy(), ref[0].numpy(), atol=1e-6)


def test_subject_bones_match_the_ik_modules_forward_kinematics(rng):
    q = random_q(rng, 4)
    log_scale = rng.normal(0.0, 0.2, 26)
    ours = ForwardKinematics()(torch.from_numpy(q).float()[None], subject=torch.from_numpy(log_scale).float()[None])
    np.testing.assert_allclose(ours[0].numpy(), keypoints_of(q, log_scale), atol=1e-5)


def test_windows_carry_each_sequences_skeleton(rng):
    q = random_q(rng, 8)
    fitted = rng.normal(0.0, 0.1, 26)
    seqs = [Sequence(q, np.zeros((8, 26, 3)), q, np.zeros((8, 2)), 25.0, {"bone_log_scale": fitted.tolist()}),
            Sequence(q, np.zeros((8, 26, 3)), q, np.zeros((8, 2)), 25.0, {"bone_scale": 1.1}),
            Sequence(q, np.zeros((8, 26, 3)), q, np.zeros((8, 2)), 25.0, {})]
    w = make_windows(seqs, 4, 4, "window")
    np.testing.assert_allclose(w["bone_log_scale"][:2], np.stack([fitted, fitted]))
    np.testing.assert_allclose(w["bone_log_scale"][2:4], np.log(1.1))
    np.testing.assert_allclose(w["bone_log_scale"][4:], 0.0)
    assert bone_log_scale({}).shape == (26,)


@pytest.mark.parametrize("skeleton, floor", [("subject", 0.0), ("average", None)])
def test_the_ground_truth_scores_zero_only_on_its_own_bones(rng, skeleton, floor):
    """The TRACE-like row given the ground truth as its observation: exact on the subject's bones, off by the
    bone differences on the average proxy's."""
    from osdbench.data.datamodule import WindowDataset
    from osdbench.training.evaluate import evaluate

    q = np.repeat(random_q(rng, 1, angle=0.5), 6, 0)
    log_scale = rng.normal(0.0, 0.15, 26)
    seq = Sequence(q, keypoints_of(q, log_scale), q, np.zeros((6, 2)), 25.0, {"bone_log_scale": log_scale.tolist()})
    ds = WindowDataset(make_windows([seq], 6, 6, "window"), ["w"])
    df, _ = evaluate(_system("filter=none", "dynamics=none", f"model.skeleton={skeleton}"), ds)
    if floor is None:
        assert df["mpjpe"].iloc[0] > 10.0
    else:
        assert df["mpjpe"].iloc[0] < 1e-3 and df["mpjpe_g"].iloc[0] < 1e-3


def test_the_loop_reads_the_subjects_feet_and_online_equals_offline(smoke_windows, rng):
    """A simulating row's feet features come from the subject's bones (a longer shank changes the rollout);
    the online tracker given the same skeleton reproduces the offline rollout."""
    from osdbench.method.tracker import OnlineTracker

    system = _system("filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias")
    obs = smoke_windows[:2, :6]
    subject = torch.zeros(2, 26)
    subject[:, ANKLE] = 0.3
    with torch.inference_mode():
        plain = system.rollout(obs)["q"]
        own = system.rollout(obs, subject=subject)["q"]
    assert not torch.allclose(plain, own)
    tracker = OnlineTracker(system, subject=subject)
    online = torch.stack([tracker.step(obs[:, t]) for t in range(obs.shape[1])], 1)
    torch.testing.assert_close(online, own)
    average = _system("filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "model.skeleton=average")
    average.load_state_dict(system.state_dict())
    with torch.inference_mode():
        torch.testing.assert_close(average.rollout(obs, subject=subject)["q"], plain)


def test_the_loop_state_carries_the_subjects_feet(smoke_windows):
    """After a step, the loop's foot points (what the network reads as foot features) are those of the
    step's start pose on the subject's bones, by the IK module's forward kinematics."""
    from osdbench.core.metrics import FOOT_POINTS

    system = _system("filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias")
    obs = smoke_windows[:2, :3].double()
    subject = torch.zeros(2, 26, dtype=torch.float64)
    subject[:, ANKLE] = 0.3
    subject[1, KNEE] = -0.2
    system = system.double()
    with torch.inference_mode():
        ls = system.init_loop(obs[:, 0], subject)
        start = system.loop_pose(ls).clone()  # in our convention, as the IK's forward kinematics reads it
        ls, _ = system.step(ls, obs[:, 1])
    for b in range(2):
        ref = keypoints_of(start[b:b + 1].numpy(), subject[b].numpy())[0, list(FOOT_POINTS)]
        np.testing.assert_allclose(ls.feet[b].numpy(), ref, atol=1e-6)  # float32 bone buffers


def test_a_bodys_size_is_its_summed_bone_length_over_the_averages():
    """``bone_length_shares``: every bone scaled by 1.07 gives 1.07; the left shank doubled adds its own share
    (its length over the summed average length, by hand from the skeleton's offsets); the metadata's
    ``overall_bone_scale`` is the same number."""
    from osdbench.core.skeleton import bone_length_shares
    from osdbench.data.schema import overall_bone_scale

    shares = bone_length_shares()
    assert abs(float((shares * 1.07).sum()) - 1.07) < 1e-12
    lengths = np.linalg.norm(Skeleton().offsets, axis=-1)
    log_scale = np.zeros(26)
    log_scale[ANKLE] = np.log(2.0)
    by_hand = (lengths.sum() + lengths[ANKLE]) / lengths.sum()
    assert abs(float((shares * np.exp(log_scale)).sum()) - by_hand) < 1e-12
    assert abs(overall_bone_scale({"bone_log_scale": log_scale}) - by_hand) < 1e-12
    assert abs(overall_bone_scale({"bone_scale": 0.9}) - 0.9) < 1e-12


def test_root_scale_undoes_the_observation_models_scale_ambiguity(rng):
    """``model.root_scale: subject``: a root path drawn through the observation model's scale ambiguity
    (``scale_displacement``, gain 1, a camera 4 m away) for a subject of size 1.1, then aligned at its first frame
    as the recordings are (x, y to the origin), comes back to the true path in x and y; the height is left as
    given, and without the subject's bones (or with ``none``) nothing changes."""
    from osdbench.core import state
    from osdbench.data.observation import scale_displacement

    t = 30
    root = np.cumsum(rng.normal(0, 0.03, (t, 3)), 0) + np.array([0.0, 0.0, 0.9])
    root[:, :2] -= root[0, :2]  # the truth starts at the origin
    seen = root + scale_displacement(root, np.array([4.0, -1.0, 1.2]), bone_scale=1.1, gain=1.0)
    seen[:, :2] -= seen[0, :2]  # the alignment at the recording's first frame
    obs = torch.from_numpy(np.repeat(random_q(rng, 1), t, 0))[None].clone()  # (1, T, 67)
    obs[0, :, state.ROOT_POS] = torch.from_numpy(seen)
    subject = torch.full((1, 26), np.log(1.1), dtype=torch.float64)
    system = _system("model.root_scale=subject")
    sized = system.sized_observation(obs, subject)
    np.testing.assert_allclose(sized[0, :, :2].numpy(), root[:, :2], atol=1e-6)
    assert not np.allclose(obs[0, :, :2].numpy(), root[:, :2], atol=1e-3)  # it was off before
    torch.testing.assert_close(sized[..., 2:], obs[..., 2:])
    assert system.sized_observation(obs, None) is obs
    assert _system().sized_observation(obs, subject) is obs
    torch.testing.assert_close(system.sized_observation(obs[:, 5], subject), sized[:, 5])  # one frame (B, 67)


def test_the_sized_loop_online_equals_offline(smoke_windows):
    """``model.root_scale: subject`` frame by frame in the tracker gives the offline rollout's poses, which differ
    from the unscaled loop's."""
    from osdbench.method.tracker import OnlineTracker

    system = _system("filter=kalmannet", "dynamics=pd_inertia_bias", "model.root_scale=subject")
    obs = smoke_windows[:2, :8]
    subject = torch.full((2, 26), 0.1)
    with torch.inference_mode():
        own = system.rollout(obs, subject=subject)["q"]
        system.root_scale = "none"
        plain = system.rollout(obs, subject=subject)["q"]
        system.root_scale = "subject"
    assert not torch.allclose(plain[..., :2], own[..., :2], atol=1e-4)
    tracker = OnlineTracker(system, subject=subject)
    online = torch.stack([tracker.step(obs[:, t]) for t in range(obs.shape[1])], 1)
    torch.testing.assert_close(online, own)
