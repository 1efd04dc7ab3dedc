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
from osdbench.core.skeleton import JOINT_NAMES, KEYPOINT_NAMES, Skeleton
from osdbench.data import conventions as cv
from osdbench.data.cmu import asset_path, load_asset
from osdbench.data.trace import SMPL_FOR_JOINT, SMPL_TO_OURS
from osdbench.data.windows import resample
from osdbench.simulators.kinematics import forward_kinematics

CAMS = ("54138969", "55011271", "58860488", "60457274")


def known_motion(n: int = 80, clip: str = "07_01", fps: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """A real walk (CMU clip, retargeted) at ``fps`` on the default skeleton: q (T, 67), keypoints (T, 26, 3)."""
    seq = next(s for s in load_asset(asset_path()) if s.meta["name"] == clip)
    keep = int(np.ceil(n * seq.fps / fps)) + 1
    seq.q = seq.q[:keep]
    seq.keypoints, seq.observation, seq.contacts = (a[:keep] for a in (seq.keypoints, seq.observation, seq.contacts))
    q = resample(seq, fps).q[:n]
    kp = forward_kinematics(torch.from_numpy(q), torch.from_numpy(Skeleton().offsets)).numpy()
    return q, kp


# =========================================================================================
# a walk on a floor: feet planted by construction
# =========================================================================================
def _rest_keypoints() -> np.ndarray:
    return forward_kinematics(state.identity_q(1), torch.from_numpy(Skeleton().offsets)).numpy()[0]


def planted_walk(fps: float, seconds: float, speed: float = 1.2, ankle_height: float = 0.07,
                 stance_share: float = 0.6, stride: float = 1.2) -> tuple[np.ndarray, np.ndarray]:
    """A walk along +y at ``speed`` on a floor at z = 0, built point by point on the proxy's bones:
    keypoints (T, 26, 3) and the true stance (T, 2) bool (left, right): the foot planted and not moved
    since the previous frame (the first frame compared with the second, as the paper's contact rule).

    Each foot is planted for ``stance_share`` of a gait cycle (``stride`` / ``speed`` seconds; the right
    foot half a cycle later): its ankle fixed ``ankle_height`` above the floor, its foot and toe points on
    the floor (the foot pitched down, the toe flat); it swings to the next plant at constant horizontal speed on an arc
    with the same foot shape, so no foot point is ever below the floor. Knees by two-link IK in the sagittal plane;
    the upper body is the rest pose carried by the root."""
    rest = _rest_keypoints()
    n = int(round(seconds * fps)) + 1
    t = np.arange(n) / fps
    thigh = np.linalg.norm(rest[2] - rest[1])
    shank = np.linalg.norm(rest[3] - rest[2])
    foot_len = np.linalg.norm(rest[4] - rest[3])
    toe_len = np.linalg.norm(rest[5] - rest[4])
    half = 0.5 * stance_share * stride
    hip_z = ankle_height + np.sqrt((0.985 * (thigh + shank)) ** 2 - half ** 2)
    root = np.stack([np.zeros(n), speed * t, np.full(n, hip_z - (rest[1, 2] - rest[0, 2]))], -1)
    kp = rest[None] + root[:, None] - rest[0]
    period = stride / speed
    stance = np.zeros((n, 2), bool)
    foot_shape = np.array([[0, np.sqrt(foot_len ** 2 - ankle_height ** 2), -ankle_height],
                           [0, np.sqrt(foot_len ** 2 - ankle_height ** 2) + toe_len, -ankle_height]])
    for side, (hip_i, offset) in enumerate(((1, 0.0), (6, 0.5))):
        cycle = t / period + offset
        k, phase = np.floor(cycle), cycle % 1.0
        plant = stride * (k + 0.5 * stance_share - offset)           # the ankle under the hip at mid-stance
        swing = np.clip((phase - stance_share) / (1 - stance_share), 0, 1)
        ankle = np.stack([kp[:, hip_i, 0], plant + stride * swing, ankle_height + 0.10 * np.sin(np.pi * swing)], -1)
        still = np.linalg.norm(np.diff(ankle, axis=0), axis=-1) < 1e-9  # planted: not moved since the last frame
        stance[:, side] = np.concatenate([still[:1], still])
        hip = kp[:, hip_i]
        d = ankle - hip
        dist = np.linalg.norm(d, axis=-1, keepdims=True)
        u = d / dist
        fwd = np.array([0.0, 1.0, 0.0]) - (u @ np.array([0.0, 1.0, 0.0]))[:, None] * u
        fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
        cos_a = (thigh ** 2 + dist ** 2 - shank ** 2) / (2 * thigh * dist)
        knee = hip + thigh * (cos_a * u + np.sqrt(1 - cos_a ** 2) * fwd)
        kp[:, hip_i + 1], kp[:, hip_i + 2] = knee, ankle
        kp[:, hip_i + 3], kp[:, hip_i + 4] = ankle + foot_shape[0], ankle + foot_shape[1]
    return kp, stance


def standing_q(kp: np.ndarray) -> np.ndarray:
    """A stand-in TRACE subject for a walk given as points: the root where the walk's root is, upright,
    zero joint angles (the feet tests do not read the observation)."""
    q = state.identity_q(len(kp)).numpy()
    q[:, state.ROOT_POS] = kp[:, 0]
    return q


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
# Fit3D and SportsPose joints, by the datasets' own definitions (not osdbench.data.conventions)
# =========================================================================================
#: COCO's 17 keypoints in COCO's order; the body joints sit on the proxy's keypoint of the same joint
COCO17 = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
          "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
          "right_knee", "left_ankle", "right_ankle")
COCO_HEAD = {"nose": [0, 0.10, 0.02], "left_eye": [-0.03, 0.09, 0.04], "right_eye": [0.03, 0.09, 0.04],
             "left_ear": [-0.07, 0.0, 0.0], "right_ear": [0.07, 0.0, 0.0]}  # around the proxy's head (x right)
#: Fit3D ``joints3d_25``: Human3.6M's 17 (pelvis, right leg, left leg, spine, thorax, neck, head, left arm,
#: right arm), then two points per foot and hand — 17-18 on the right ankle, 19-20 on the left, 21-22 on
#: the left wrist, 23-24 on the right (the limbs imar_vision_datasets_tools draws) — as proxy keypoints
FIT3D25 = ("root", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "thorax", "neck", "head",
           "head_top", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist",
           "r_foot", "r_toe", "l_foot", "l_toe", "l_hand", "l_hand", "r_hand", "r_hand")


def coco_joints(kp: np.ndarray) -> np.ndarray:
    """Proxy keypoints (T, 26, 3) -> COCO-17 joints (T, 17, 3)."""
    out = np.zeros((len(kp), 17, 3))
    for j, name in enumerate(COCO17):
        if name in COCO_HEAD:
            out[:, j] = kp[:, KEYPOINT_NAMES.index("head")] + np.array(COCO_HEAD[name])
        else:
            side, part = name.split("_")
            out[:, j] = kp[:, KEYPOINT_NAMES.index(f"{side[0]}_{part}")]
    return out


# =========================================================================================
# Fit3D
# =========================================================================================
FIT3D_CAM = "60457274"


def write_fit3d(root: Path, q: np.ndarray, kp: np.ndarray, subject: str = "s09", action: str = "squat",
                extra_video_frames: int = 12, missing=(), trace_layout: str = "authors"):
    """``root``: the dataset's ``train/`` folder. TRACE results where the authors' data_gen.py keeps them,
    ``root/../TRACE_results`` (``trace_layout="authors"``), or inside ``train/`` (``"inside"``)."""
    ang, centre = _look_at(2.0)
    r = cv.h36m_rotation(ang)
    j25 = kp[:, [KEYPOINT_NAMES.index(n) for n in FIT3D25]]
    (root / subject / "joints3d_25").mkdir(parents=True, exist_ok=True)
    (root / subject / "joints3d_25" / f"{action}.json").write_text(json.dumps({"joints3d_25": j25.tolist()}))
    cam_dir = root / subject / "camera_parameters" / FIT3D_CAM
    cam_dir.mkdir(parents=True, exist_ok=True)
    (cam_dir / f"{action}.json").write_text(json.dumps({
        "extrinsics": {"R": r.tolist(), "T": [centre.tolist()]},
        "intrinsics_w_distortion": {"f": [[1000.0, 1000.0]], "c": [[450.0, 450.0]], "k": [[0.0, 0.0, 0.0]],
                                    "p": [[0.0, 0.0]]},
        "intrinsics_wo_distortion": {"f": [1000.0, 1000.0], "c": [450.0, 450.0]}}))
    trace_root = root.parent / "TRACE_results" if trace_layout == "authors" else root / "TRACE_results"
    write_trace(trace_root / subject / FIT3D_CAM / action / f"{action}.mp4.npz", q,
                cv.Camera(r, centre), missing, extra_frames=extra_video_frames)


# =========================================================================================
# SportsPose
# =========================================================================================
def write_sportspose(root: Path, q: np.ndarray, kp: np.ndarray, subject: str = "S12",
                     recording: str = "tennis0020", camera_index: int = 3, rotations: int = 1,
                     fps: float = 90.0, timing: str = "times_ms"):
    """``timing``: what ``<recording>_timing.pkl`` holds — ``times_ms`` (the capture clock at ``fps``, with
    sub-millisecond jitter, from an epoch time, per camera, plus ``video_index``), ``video_index`` (the
    frame counter only) or ``none`` (no timing file)."""
    session = root / "data" / "indoors" / subject
    act = session / recording.rstrip("0123456789")
    act.mkdir(parents=True, exist_ok=True)
    z_down = np.diag([-1.0, 1.0, -1.0])  # SportsPose's world: z down (x mirrored to stay right-handed)
    np.save(act / f"{recording}.npy", (coco_joints(kp) @ z_down.T).astype(np.float32))
    n = len(q)
    jitter = np.random.default_rng(0).uniform(-0.3, 0.3, (4, n))
    info = {"video_path": ["indoors", subject, recording], "video_index": [np.arange(n)] * 4}
    if timing == "times_ms":
        info["times_ms"] = [1.65e12 + 7.0 * c + np.arange(n) * 1000.0 / fps + jitter[c] for c in range(4)]
    if timing != "none":
        with open(act / f"{recording}_timing.pkl", "wb") as f:
            pickle.dump(info, f)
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
