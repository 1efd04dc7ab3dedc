"""Miniature copies of the real datasets' files, written from a known world-frame motion through the
**forward** conventions (world -> camera, -> the dataset's joint order and axes, -> TRACE detections).

Formats follow the writers' own code: h36m-fetch ``process_all.py`` (annot.h5) and Human3.6M's
``metadata.xml``; the authors' ``camera_h36m.npy``; Fit3D's JSON as read by imar_vision_datasets_tools;
SportsPose's ``.npy`` / ``_timing.pkl`` / ``calib.pkl`` as read by its loader; ROMP trace2's result
``.npz`` (one row per detection, 14 output keys). Loading a fixture must give back the known motion.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import h5py
import numpy as np
import torch
from scipy.spatial.transform import Rotation

from osdbench.core import state
from osdbench.data import conventions as cv
from osdbench.data.cmu import asset_path
from osdbench.data.schema import load_sequences
from osdbench.data.trace import SMPL_FOR_JOINT, SMPL_TO_OURS
from osdbench.data.windows import resample
from osdbench.simulators.kinematics import forward_kinematics
from osdbench.core.skeleton import JOINT_NAMES, Skeleton

CAMS = ("54138969", "55011271", "58860488", "60457274")


def known_motion(n50: int = 80, clip: str = "07_01") -> tuple[np.ndarray, np.ndarray]:
    """A real walk (CMU clip, retargeted) at 50 Hz on the default skeleton: q (T, 67), keypoints (T, 26, 3)."""
    seq = next(s for s in load_sequences(asset_path()) if s.meta["name"] == clip)
    seq.q = seq.q[: n50 // 2 + 1]
    seq.keypoints, seq.observation, seq.contacts = (a[: n50 // 2 + 1] for a in
                                                    (seq.keypoints, seq.observation, seq.contacts))
    q = resample(seq, 50.0).q[:n50]
    kp = forward_kinematics(torch.from_numpy(q), torch.from_numpy(Skeleton().offsets)).numpy()
    return q, kp


def dataset_joints(kp: np.ndarray, joint_map: cv.JointMap) -> np.ndarray:
    """Our keypoints (T, 26, 3) -> the dataset's joints (T, J, 3); joints we do not use sit at the root."""
    out = np.repeat(kp[:, :1], joint_map.n_joints, axis=1).copy()
    for k, src in zip(joint_map.ids, joint_map.sources):
        if len(src) == 1:
            out[:, src[0]] = kp[:, k]
    return out


# =========================================================================================
# TRACE
# =========================================================================================
def smpl_for(q: np.ndarray, camera: cv.Camera) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of trace.smpl_to_q: camera-frame (cam_trans (T, 3), smpl_thetas (T, 72)) reproducing q."""
    qt = torch.from_numpy(q)
    a = SMPL_TO_OURS
    m = camera.rotation_to_ours
    root_cam = m.T @ state.quat_to_matrix(state.root_quat(qt)).numpy() @ a
    thetas = np.zeros((len(q), 72))
    thetas[:, :3] = Rotation.from_matrix(root_cam).as_rotvec()
    ang = torch.from_numpy(q[:, state.JOINT_ANGLES].reshape(-1, 20, 3))
    for j, name in enumerate(JOINT_NAMES):
        s = SMPL_FOR_JOINT[name][-1]
        thetas[:, 3 * s: 3 * s + 3] = Rotation.from_matrix(
            a.T @ state.euler_zxy_to_matrix(ang[:, j]).numpy() @ a).as_rotvec()
    return camera.to_camera(state.root_position(qt).numpy()), thetas


def write_trace(path: Path, q: np.ndarray, camera: cv.Camera, missing=(), bystander_frames: int = 0,
                extra_frames: int = 0) -> None:
    """A trace2 result: the subject (track 1) on every frame but ``missing`` (plus ``extra_frames`` more
    frames of video), a bystander (track 2) on the first ``bystander_frames``; rows per 8-frame clip,
    one track after another, float32 outputs, int64 indices."""
    q = np.concatenate([q, np.repeat(q[-1:], extra_frames, 0)])
    cam_trans, thetas = smpl_for(q, camera)
    n = len(q)
    rows = {k: [] for k in ("frame", "track", "cam", "theta")}
    for clip in range(0, n, 8):
        for track in (1, 2):
            for f in range(clip, min(n, clip + 8)):
                if track == 1 and f in missing or track == 2 and f >= bystander_frames:
                    continue
                off = np.array([1.5, 0.0, 1.0]) if track == 2 else 0.0
                rows["frame"].append(f)
                rows["track"].append(track)
                rows["cam"].append(cam_trans[f] + off)
                rows["theta"].append(thetas[f])
    nr = len(rows["frame"])
    f32 = np.float32
    outputs = {
        "reorganize_idx": np.array(rows["frame"], np.int64), "track_ids": np.array(rows["track"], np.int64),
        "cam_trans": np.array(rows["cam"], f32), "smpl_thetas": np.array(rows["theta"], f32),
        "smpl_betas": np.zeros((nr, 10), f32), "j3d": np.zeros((nr, 44, 3), f32),
        "joints_h36m17": np.zeros((nr, 17, 3), f32), "pj2d": np.zeros((nr, 44, 2), f32),
        "pj2d_org": np.zeros((nr, 44, 2), f32), "pj2d_org_h36m17": np.zeros((nr, 17, 2), f32),
        "world_cams": np.zeros((nr, 3), f32), "world_trans": np.zeros((nr, 3), f32),
        "world_global_rots": np.zeros((nr, 3), f32), "center_confs": np.full(nr, 0.9, f32),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    imgpaths = [f"/frames/{path.stem}/{i:06d}.jpg" for i in range(n)]
    np.savez(path, outputs=np.array(outputs, dtype=object), imgpaths=np.array(imgpaths))
    np.savez(path.with_name(path.name.replace(".npz", "_tracking.npz")), tracking=np.array({}, dtype=object),
             kp3ds=np.array({}, dtype=object))


def _look_at(angle: float, distance: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Human3.6M-style camera angles (a, b, c) and centre C (metres) viewing the origin from ``angle``."""
    centre = np.array([distance * np.sin(angle), -distance * np.cos(angle), 1.6])
    z = -centre / np.linalg.norm(centre)                       # optical axis towards the origin
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)                                         # image y points down
    r = np.stack([x, y, z])                                    # world -> camera
    a, b, c = Rotation.from_matrix(r).as_euler("XYZ")          # R = Rx(a) Ry(b) Rz(c)
    return np.array([a, b, c]), centre


# =========================================================================================
# Human3.6M
# =========================================================================================
def h36m_cameras(subject: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    s = int(subject[1:])
    return {cam: _look_at(0.4 + 1.5 * i + 0.01 * s) for i, cam in enumerate(CAMS)}


def write_h36m_cameras(root: Path, subjects: list[str], source: str = "metadata") -> None:
    cams = {subj: h36m_cameras(subj) for subj in subjects}
    if source == "npy":
        arr = np.zeros((7, 4, 15))
        for s, subj in enumerate(("S1", "S5", "S6", "S7", "S8", "S9", "S11")):
            for c, cam in enumerate(CAMS):
                ang, centre = cams.get(subj, h36m_cameras(subj))[cam]
                arr[s, c, :3] = ang
                arr[s, c, 3:6] = -cv.h36m_rotation(ang) @ centre * 1000.0  # t = -R C (mm)
                arr[s, c, 6:10] = [1145.0, 1144.0, 512.0, 515.0]
        np.save(root / "camera_h36m.npy", arr)
        return
    w0 = np.zeros(4 * 11 * 6 + 4 * 9)
    for c, cam in enumerate(CAMS):
        for s in range(11):
            ang, centre = h36m_cameras(f"S{s + 1}")[cam]
            w0[(c * 11 + s) * 6:(c * 11 + s) * 6 + 6] = np.concatenate([ang, centre * 1000.0])
        w0[264 + 9 * c: 264 + 9 * c + 4] = [1145.0, 1144.0, 512.0, 515.0]
    header = "<tr><td></td><td></td>" + "".join(f"<td>S{s}</td>" for s in range(1, 12)) + "</tr>"
    rows = ["<tr><td>13</td><td>1</td>" + "".join("<td>Walking</td>" for _ in range(11)) + "</tr>",
            "<tr><td>13</td><td>2</td>" + "".join("<td>Walking 1</td>" for _ in range(11)) + "</tr>"]
    actions = ["Directions", "Discussion", "Eating", "Greeting", "Phoning", "Posing", "Purchases", "Sitting",
               "SittingDown", "Smoking", "TakingPhoto", "Waiting", "Walking", "WalkingDog", "WalkTogether"]
    xml = ("<?xml version=\"1.0\"?>\n<h36m><mapping>" + header + "".join(rows) + "</mapping><actionnames>"
           + "".join(f"<item>{a}</item>" for a in actions) + "</actionnames><dbcameras><index2id>"
           + "".join(f"<item>{c}</item>" for c in CAMS) + "</index2id></dbcameras><w0>["
           + " ".join(f"{v:.6f}" for v in w0) + "]</w0></h36m>\n")
    (root / "metadata.xml").write_text(xml)


def write_h36m(root: Path, q: np.ndarray, kp: np.ndarray, subject: str = "S9", action: str = "Walking",
               sub: int = 1, step: int = 1, missing=(), bystander_frames: int = 0, trace_naming: str = "authors"):
    """h36m-fetch's annot.h5 (camera-frame poses in mm, blocks per camera in the real order, 1-based frames
    every ``step``-th) and one TRACE result per camera."""
    cams = h36m_cameras(subject)
    rows = np.arange(0, len(q), step)
    blocks = {k: [] for k in ("pose/2d", "pose/3d-univ", "pose/3d", "frame", "camera", "subject", "action",
                              "subaction")}
    intr = {}
    for cam in CAMS:
        ang, centre = cams[cam]
        camera = cv.Camera(cv.h36m_rotation(ang), centre)
        j32 = camera.to_camera(dataset_joints(kp, cv.H36M32)[rows]) * 1000.0
        blocks["pose/3d-univ"].append(j32)
        blocks["pose/3d"].append(j32)
        blocks["pose/2d"].append(1145.0 * j32[..., :2] / j32[..., 2:] + 512.0)
        blocks["frame"].append(rows + 1)
        for k, v in (("camera", int(cam)), ("subject", int(subject[1:])), ("action", 13), ("subaction", sub)):
            blocks[k].append(np.full(len(rows), v))
        intr[f"intrinsics/{cam}"] = np.array([1145.0, 512.0, 1144.0, 515.0])
        if trace_naming == "authors":
            path = root / "TRACE_results" / subject / f"{action}-{sub}" / f"{cam}.npz"
        else:
            video = "Walking" if sub == 1 else "Walking 1"
            path = root / "TRACE_results" / subject / f"{video}.{cam}.mp4.npz"
        write_trace(path, q, camera, missing, bystander_frames)
    d = root / "processed" / subject / f"{action}-{sub}"
    d.mkdir(parents=True, exist_ok=True)
    with h5py.File(d / "annot.h5", "w") as f:
        for k, v in blocks.items():
            f.create_dataset(k, data=np.concatenate(v))
        for k, v in intr.items():
            f.create_dataset(k, data=v)


# =========================================================================================
# Fit3D
# =========================================================================================
FIT3D_CAM = "60457274"


def write_fit3d(root: Path, q: np.ndarray, kp: np.ndarray, subject: str = "s09", action: str = "squat",
                extra_video_frames: int = 12, missing=()):
    ang, centre = _look_at(2.0)
    r = cv.h36m_rotation(ang)
    j25 = dataset_joints(kp, cv.FIT3D25)
    j25[:, 17:21] = kp[:, [9, 10, 4, 5]]  # foot points near the feet, hand points near the hands
    j25[:, 21:25] = kp[:, [17, 17, 22, 22]]
    (root / subject / "joints3d_25").mkdir(parents=True, exist_ok=True)
    (root / subject / "joints3d_25" / f"{action}.json").write_text(json.dumps({"joints3d_25": j25.tolist()}))
    cam_dir = root / subject / "camera_parameters" / FIT3D_CAM
    cam_dir.mkdir(parents=True, exist_ok=True)
    (cam_dir / f"{action}.json").write_text(json.dumps({
        "extrinsics": {"R": r.tolist(), "T": [centre.tolist()]},
        "intrinsics_w_distortion": {"f": [[1000.0, 1000.0]], "c": [[450.0, 450.0]], "k": [[0.0, 0.0, 0.0]],
                                    "p": [[0.0, 0.0]]},
        "intrinsics_wo_distortion": {"f": [1000.0, 1000.0], "c": [450.0, 450.0]}}))
    write_trace(root / "TRACE_results" / subject / FIT3D_CAM / action / f"{action}.mp4.npz", q,
                cv.Camera(r, centre), missing, extra_frames=extra_video_frames)


# =========================================================================================
# SportsPose
# =========================================================================================
def write_sportspose(root: Path, q: np.ndarray, kp: np.ndarray, subject: str = "S12",
                     recording: str = "tennis0020", camera_index: int = 3, rotations: int = 1):
    session = root / "data" / "indoors" / subject
    act = session / recording.rstrip("0123456789")
    act.mkdir(parents=True, exist_ok=True)
    coco = dataset_joints(kp, cv.COCO17)
    head = kp[:, 24]
    for name, off in (("nose", [0, 0.10, 0.02]), ("left_eye", [-0.03, 0.09, 0.04]), ("right_eye", [0.03, 0.09, 0.04]),
                      ("left_ear", [-0.07, 0.0, 0.0]), ("right_ear", [0.07, 0.0, 0.0])):
        coco[:, cv.COCO17_NAMES.index(name)] = head + np.array(off)
    z_down = cv.up_rotation("-z")  # its own inverse
    np.save(act / f"{recording}.npy", (coco @ z_down.T).astype(np.float32))
    with open(act / f"{recording}_timing.pkl", "wb") as f:
        pickle.dump({"video_path": ["indoors", subject, recording], "video_index": [np.arange(len(q))] * 4,
                     "times_ms": [np.arange(len(q)) * 20.0] * 4}, f)
    calib, rots = [], []
    for i in range(4):
        ang, centre = _look_at(0.7 + 1.3 * i)
        r_ours = cv.h36m_rotation(ang)            # world (ours) -> camera
        r = r_ours @ z_down                       # SportsPose world (z down) -> camera
        t = -r @ (z_down @ centre)                # x_c = R x_w + T
        calib.append({"f": np.array([1200.0, 1200.0]), "c": np.array([960.0, 540.0]), "k": np.zeros(5),
                      "R": r, "T": t, "tpr": Rotation.from_matrix(r).as_rotvec()})
        rots.append(rotations if i == camera_index else 0)
    with open(session / "calib.pkl", "wb") as f:
        pickle.dump({"calibration": calib, "numtimesrot90clockwise": rots}, f)
    c = calib[camera_index]
    camera = cv.Camera.from_opencv(c["R"], c["T"], z_down).rotated_image(rotations)
    number = int(recording[-4:])
    write_trace(root / "TRACE_results" / "indoors" / subject / recording /
                f"CAM{camera_index}_rotated_video_{number}.avi.npz", q, camera)
