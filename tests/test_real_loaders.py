"""Real-protocol loaders on fixture files written here in the datasets' formats."""

import json

import h5py
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from osdbench import state
from osdbench.config import compose
from osdbench.data import real
from osdbench.data.schema import DataError
from osdbench.simulators.kinematics import forward_kinematics
from osdbench.simulators.skeleton import Skeleton

# camera looking along world +y from (0, -5, 1): x_cam = x, y_cam = -z (down), z_cam = y (optical axis)
R_WORLD_TO_CAM = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
CAM_CENTRE = np.array([0.0, -5.0, 1.0])


def test_trace_to_q_hand_case():
    cam_trans = np.array([[0.0, 0.0, 5.0]])
    thetas = np.zeros((1, 72))
    q = real.trace_to_q(cam_trans, thetas, R_WORLD_TO_CAM.T, CAM_CENTRE)
    # pelvis: origin 5 m along the optical axis plus the SMPL pelvis offset, mapped to the world
    expect = R_WORLD_TO_CAM.T @ (np.array([0, 0, 5.0]) + real.SMPL_PELVIS) + CAM_CENTRE
    assert np.allclose(q[0, :3], expect)
    # zero global orient in a y-down camera: the body frame maps to world via R_cw A^T
    r = state.quat_to_matrix(state.root_quat(torch.from_numpy(q))).numpy()[0]
    assert np.allclose(r, R_WORLD_TO_CAM.T @ real.SMPL_TO_OURS.T, atol=1e-12)
    assert np.allclose(q[0, state.JOINT_ANGLES], 0.0)


def _gt_pose(t=30):
    """A standing, slowly turning proxy (T, 67) and its keypoints (T, 26, 3)."""
    q = state.identity_q(t, dtype=torch.float64)
    yaw = torch.linspace(0, 0.5, t)
    quat = state.quat_exp(torch.stack([torch.zeros(t), torch.zeros(t), yaw], -1).double())
    q = state.with_root_quat(q, quat)
    q[:, 0] = 0.3
    q[:, 1] = 1.0
    q[:, 2] = 0.92
    ang = state.joint_angles(q).clone()
    ang[:, 11, 2] = -1.2  # arms down
    ang[:, 15, 2] = 1.2
    q = state.compose_q(state.root_position(q), state.root_quat(q), ang)
    kp = forward_kinematics(q, torch.from_numpy(Skeleton().offsets))
    return q.numpy(), kp.numpy()


def _trace_for(q: np.ndarray, r_w2c: np.ndarray, c_w: np.ndarray) -> dict:
    """The inverse of trace_to_q: SMPL camera-frame outputs that reproduce q."""
    qt = torch.from_numpy(q)
    r_root = state.quat_to_matrix(state.root_quat(qt)).numpy()
    root_cam = r_w2c @ r_root @ real.SMPL_TO_OURS  # A^T^-1 = A
    pelvis_cam = (state.root_position(qt).numpy() - c_w) @ r_w2c.T
    cam_trans = pelvis_cam - np.einsum("tij,j->ti", root_cam, real.SMPL_PELVIS)
    thetas = np.zeros((len(q), 72))
    thetas[:, :3] = Rotation.from_matrix(root_cam).as_rotvec()
    a = real.SMPL_TO_OURS
    ang = torch.from_numpy(q[:, state.JOINT_ANGLES].reshape(-1, 20, 3))
    for j, name in enumerate(real.JOINT_NAMES):
        s = real.SMPL_FOR_JOINT[name][-1]  # single-SMPL-joint mapping (thorax: put it all on spine3)
        r = a.T @ state.euler_zxy_to_matrix(ang[:, j]).numpy() @ a
        thetas[:, 3 * s: 3 * s + 3] = Rotation.from_matrix(r).as_rotvec()
    return {"cam_trans": cam_trans, "smpl_thetas": thetas}


def _check_sequences(seqs, q, kp, n_expected, mapping):
    assert len(seqs) == n_expected
    for s in seqs:
        assert np.allclose(s.observation[:, :3], q[:, :3], atol=1e-6)
        assert np.allclose(np.abs((s.observation[:, 3:6] * q[:, 3:6]).sum(-1) + s.observation[:, 66] * q[:, 66]),
                           1.0, atol=1e-6)
        assert np.allclose(s.observation[:, state.JOINT_ANGLES], q[:, state.JOINT_ANGLES], atol=1e-6)
        measured = sorted(mapping.values())
        assert np.allclose(s.keypoints[:, measured], kp[:, measured], atol=1e-6)
        assert s.contacts.shape == (len(q), 2) and s.contacts.mean() > 0.5  # standing: feet in contact


def test_h36m_loader_roundtrip(tmp_path):
    q, kp = _gt_pose()
    t = len(q)
    pose32 = np.zeros((t, 32, 3))
    for h, ours in real.H36M32_TO_OURS.items():
        pose32[:, h] = kp[:, ours] * 1000.0
    seq_dir = tmp_path / "processed" / "S9" / "Walking-1"
    seq_dir.mkdir(parents=True)
    cams = ["54138969", "60457274"]
    with h5py.File(seq_dir / "annot.h5", "w") as f:
        f["pose/3d-univ"] = np.concatenate([pose32, pose32])
        f["camera"] = np.array([int(cams[0])] * t + [int(cams[1])] * t)
        f["frame"] = np.concatenate([np.arange(t), np.arange(t)])
    (tmp_path / "cameras.json").write_text(json.dumps(
        {c: {"R": R_WORLD_TO_CAM.tolist(), "T": (CAM_CENTRE * 1000).tolist()} for c in cams}))
    (tmp_path / "trace" / "S9").mkdir(parents=True)
    for c in cams:
        np.savez(tmp_path / "trace" / "S9" / f"Walking-1.{c}.npz",
                 outputs=np.array(_trace_for(q, R_WORLD_TO_CAM, CAM_CENTRE), dtype=object))
    cfg = compose(["dataset=h36m", f"dataset.root={tmp_path}", "dataset.ik_iters=30", "dataset.source_fps=25"])
    seqs = real.h36m(cfg)
    _check_sequences(seqs, q, kp, 2, real.H36M32_TO_OURS)
    assert {s.meta["split"] for s in seqs} == {"test"} and seqs[0].meta["camera"] == cams[0]


def test_fit3d_and_sportspose_loaders_roundtrip(tmp_path):
    q, kp = _gt_pose()
    j17 = np.zeros((len(q), 17, 3))
    for h, ours in real.H36M17_TO_OURS.items():
        j17[:, h] = kp[:, ours]
    j25 = np.concatenate([j17, np.zeros((len(q), 8, 3))], 1)
    subj = tmp_path / "fit3d" / "s03"
    (subj / "joints3d_25").mkdir(parents=True)
    (subj / "joints3d_25" / "squat.json").write_text(json.dumps({"joints3d_25": j25.tolist()}))
    (subj / "camera_parameters" / "50591643").mkdir(parents=True)
    (subj / "camera_parameters" / "50591643" / "squat.json").write_text(json.dumps(
        {"extrinsics": {"R": R_WORLD_TO_CAM.tolist(), "T": [CAM_CENTRE.tolist()]}}))
    (tmp_path / "fit3d" / "trace" / "s03").mkdir(parents=True)
    np.savez(tmp_path / "fit3d" / "trace" / "s03" / "squat.50591643.npz",
             outputs=np.array(_trace_for(q, R_WORLD_TO_CAM, CAM_CENTRE), dtype=object))
    cfg = compose(["dataset=fit3d", f"dataset.root={tmp_path / 'fit3d'}", "dataset.ik_iters=30"])
    seqs = real.fit3d(cfg)
    _check_sequences(seqs, q, kp, 1, real.H36M17_TO_OURS)
    assert seqs[0].meta["split"] == "train"

    act = tmp_path / "sp" / "S12" / "tennis"
    act.mkdir(parents=True)
    np.save(act / "joints3d.npy", j17)
    (act / "camera.json").write_text(json.dumps({"R": R_WORLD_TO_CAM.tolist(), "T": CAM_CENTRE.tolist()}))
    (tmp_path / "sp" / "trace" / "S12").mkdir(parents=True)
    np.savez(tmp_path / "sp" / "trace" / "S12" / "tennis.npz",
             outputs=np.array(_trace_for(q, R_WORLD_TO_CAM, CAM_CENTRE), dtype=object))
    cfg = compose(["dataset=sportspose", f"dataset.root={tmp_path / 'sp'}", "dataset.ik_iters=30"])
    seqs = real.sportspose(cfg)
    _check_sequences(seqs, q, kp, 1, real.H36M17_TO_OURS)
    assert seqs[0].meta["split"] == "test"


@pytest.mark.parametrize("name", ["h36m", "fit3d", "sportspose"])
def test_missing_root_says_what_to_download(tmp_path, name):
    cfg = compose([f"dataset={name}", f"dataset.root={tmp_path / 'nowhere'}"])
    with pytest.raises(DataError, match="download"):
        getattr(real, name)(cfg)


def test_trace_file_errors(tmp_path):
    with pytest.raises(DataError, match="file not found; run TRACE"):
        real.load_trace(tmp_path / "x.npz")
    np.savez(tmp_path / "bad.npz", outputs=np.array({"cam_trans": np.zeros((3, 2))}, dtype=object))
    with pytest.raises(DataError, match=r"outputs.cam_trans': expected shape \(T, 3\)"):
        real.load_trace(tmp_path / "bad.npz")
