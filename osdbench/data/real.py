"""Loaders for the paper's real protocols (for users who hold the licensed data): Human3.6M, Fit3D and
SportsPose ground truth, each paired with TRACE output files, with the paper's subject splits
(appendix C). Ground-truth keypoints are mapped to the proxy's 26 keypoints (metres, world, z up) and
the ground-truth q is fitted to them by the same batched IK as the CMU clips; the observation q-hat is
TRACE's SMPL output converted from the camera to the world frame.

Expected files (``dataset.root``, ``dataset.trace_root``):

* **Human3.6M** as produced by the common ``h36m-fetch`` processing:
  ``<root>/processed/<S>/<Action>-<sub>/annot.h5`` with ``pose/3d-univ`` (N, 32, 3) mm world,
  ``camera`` (N,) camera ids and ``frame`` (N,); camera parameters in ``<root>/cameras.json``
  ``{"<camera id>": {"R": 3x3 world->camera, "T": [3] camera centre in world, mm}}``;
  TRACE: ``<trace_root>/<S>/<Action>-<sub>.<camera>.npz``.
* **Fit3D**: ``<root>/<subject>/joints3d_25/<action>.json`` (``{"joints3d_25": T x 25 x 3}``, metres) and
  ``<root>/<subject>/camera_parameters/<camera>/<action>.json`` (``{"extrinsics": {"R": 3x3, "T": [[3]]}}``,
  world->camera ``x_c = R (x_w - T)``); TRACE: ``<trace_root>/<subject>/<action>.<camera>.npz``.
* **SportsPose**: ``<root>/<subject>/<action>/joints3d.npy`` (T, 17, 3) metres world (Human3.6M-17 order)
  and ``<root>/<subject>/<action>/camera.json`` (``{"R": 3x3, "T": [3]}``, as Fit3D);
  TRACE: ``<trace_root>/<subject>/<action>.npz``.

Every TRACE ``.npz`` holds an ``outputs`` dict with ``cam_trans`` (T, 3) metres and ``smpl_thetas``
(T, 72) axis-angle (SMPL, camera frame).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from osdbench import state
from osdbench.registry import DATASETS
from osdbench.simulators.skeleton import JOINT_NAMES

from .contacts import contact_labels
from .schema import DataError, Sequence

log = logging.getLogger("osdbench.data")

#: SMPL joint feeding each of our 20 joints (thorax composes SMPL spine2 and spine3)
SMPL_FOR_JOINT = {"l_hip": [1], "l_knee": [4], "l_ankle": [7], "l_foot": [10], "r_hip": [2], "r_knee": [5],
                  "r_ankle": [8], "r_foot": [11], "spine": [3], "thorax": [6, 9], "l_collar": [13],
                  "l_shoulder": [16], "l_elbow": [18], "l_wrist": [20], "r_collar": [14], "r_shoulder": [17],
                  "r_elbow": [19], "r_wrist": [21], "neck": [12], "head": [15]}
#: SMPL body frame (x left, y up, z forward) -> ours (x right, y forward, z up)
SMPL_TO_OURS = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])
#: the SMPL mean-shape pelvis joint relative to the model origin (metres, SMPL frame)
SMPL_PELVIS = np.array([0.00217, -0.24078, 0.02859])

#: Human3.6M 32-joint index for our keypoints (the standard H36M names: 1 = right hip, 6 = left hip)
H36M32_TO_OURS = {0: 0, 6: 1, 7: 2, 8: 3, 9: 4, 10: 5, 1: 6, 2: 7, 3: 8, 4: 9, 5: 10, 11: 11, 12: 12,
                  16: 13, 17: 14, 18: 15, 19: 16, 24: 18, 25: 19, 26: 20, 27: 21, 13: 23, 14: 24, 15: 25}
#: Human3.6M-17 order (pelvis, r hip/knee/ankle, l hip/knee/ankle, spine, thorax, neck, head, l shoulder/
#: elbow/wrist, r shoulder/elbow/wrist) -> our keypoints; used by Fit3D's first 17 joints and SportsPose
H36M17_TO_OURS = {0: 0, 1: 6, 2: 7, 3: 8, 4: 1, 5: 2, 6: 3, 7: 11, 8: 12, 9: 23, 10: 24, 11: 14, 12: 15,
                  13: 16, 14: 19, 15: 20, 16: 21}


# =========================================================================================
# TRACE output -> q in the world frame
# =========================================================================================
def load_trace(path: Path) -> tuple[np.ndarray, np.ndarray]:
    if not path.exists():
        raise DataError(f"{path}: file not found; run TRACE on the sequence's video and save its outputs "
                        "dict (cam_trans, smpl_thetas) with np.savez there")
    try:
        z = np.load(path, allow_pickle=True)
        outputs = z["outputs"].item() if z["outputs"].dtype == object else None
    except Exception as e:  # noqa: BLE001
        raise DataError(f"{path}: field 'outputs': not readable ({e}); expected np.savez(path, outputs=dict)") from None
    if not isinstance(outputs, dict):
        raise DataError(f"{path}: field 'outputs': expected a dict with cam_trans and smpl_thetas")
    for key, width in (("cam_trans", 3), ("smpl_thetas", 72)):
        if key not in outputs:
            raise DataError(f"{path}: field 'outputs.{key}': missing")
        arr = np.asarray(outputs[key], dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != width:
            raise DataError(f"{path}: field 'outputs.{key}': expected shape (T, {width}), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise DataError(f"{path}: field 'outputs.{key}': non-finite values")
    return np.asarray(outputs["cam_trans"], np.float64), np.asarray(outputs["smpl_thetas"], np.float64)


def trace_to_q(cam_trans: np.ndarray, thetas: np.ndarray, r_wc: np.ndarray, c_w: np.ndarray) -> np.ndarray:
    """TRACE camera-frame SMPL (T, 3) / (T, 72) -> our q (T, 67) in the world frame.

    r_wc: camera -> world rotation (3, 3); c_w: camera centre in the world (3,), metres.
    """
    t = len(cam_trans)
    rots = Rotation.from_rotvec(thetas.reshape(t * 24, 3)).as_matrix().reshape(t, 24, 3, 3)
    a = SMPL_TO_OURS
    root_cam = rots[:, 0]
    root_world = r_wc @ root_cam @ a.T  # our body frame -> SMPL body -> camera -> world
    pelvis_cam = cam_trans + np.einsum("tij,j->ti", root_cam, SMPL_PELVIS)
    pelvis_world = pelvis_cam @ r_wc.T + c_w
    angles = np.zeros((t, 20, 3))
    for j, name in enumerate(JOINT_NAMES):
        r = np.broadcast_to(np.eye(3), (t, 3, 3)).copy()
        for s in SMPL_FOR_JOINT[name]:
            r = r @ rots[:, s]
        angles[:, j] = state.matrix_to_euler_zxy(torch.from_numpy(a @ r @ a.T)).numpy()
    quat = state.matrix_to_quat(torch.from_numpy(root_world))
    return state.compose_q(torch.from_numpy(pelvis_world), quat, torch.from_numpy(angles)).numpy()


def _to_z_up(p: np.ndarray, up: str) -> np.ndarray:
    if up == "z":
        return p
    if up == "y":
        return np.stack([p[..., 0], -p[..., 2], p[..., 1]], -1)  # (x, y_up, z) -> (x, -z, y): a rotation
    raise DataError(f"dataset.up_axis must be 'z' or 'y', got {up!r}")


def ground_truth(points: np.ndarray, mapping: dict[int, int], iters: int) -> tuple[np.ndarray, np.ndarray]:
    """Dataset joints (T, J, 3) metres world z up -> (q (T, 67) fitted by IK, keypoints (T, 26, 3)).

    Keypoints the dataset measures keep their measured positions; the others come from the fit.
    """
    from .cmu import fit_clip

    ids = sorted(mapping.values())
    src = {v: k for k, v in mapping.items()}
    target = points[:, [src[k] for k in ids]]
    q, kp, _, resid = fit_clip(target, ids, iters=iters)
    kp[:, ids] = target
    return q, kp


def _sequence(gt_points, mapping, q_hat, fps, meta, iters, source) -> Sequence:
    if len(q_hat) != len(gt_points):
        raise DataError(f"{source}: field 'outputs.cam_trans': {len(q_hat)} TRACE frames but the ground "
                        f"truth has {len(gt_points)}; run TRACE on the full video at the dataset's frame rate")
    q, kp = ground_truth(gt_points, mapping, iters)
    step = max(1, int(round(fps / 25.0)))
    contacts = np.repeat(contact_labels(kp[::step]), step, axis=0)[: len(kp)]
    return Sequence(q, kp, q_hat, contacts, fps, meta)


def _require_dir(path: Path, what: str, fix: str) -> Path:
    if not path.is_dir():
        raise DataError(f"{path}: {what} not found; {fix}")
    return path


def _split_of(subject: str, cfg) -> str | None:
    if subject in list(cfg.dataset.test_subjects):
        return "test"
    if subject in list(cfg.dataset.train_subjects):
        return "train"
    return None


def _subjects(folder: Path, cfg):
    """(subject folder, split) for the subject folders of the configured splits, sorted."""
    for subj in sorted(p for p in folder.iterdir() if p.is_dir()):
        split = _split_of(subj.name, cfg)
        if split is not None:
            yield subj, split


def _world_observation(trace: Path, r_w2c: np.ndarray, c_w: np.ndarray, up: str) -> np.ndarray:
    """TRACE file -> q-hat (T, 67) in our z-up world, for a camera x_c = R (x_w - c) in the dataset's world."""
    q_hat = trace_to_q(*load_trace(trace), r_w2c.T, c_w)
    return _rotate_q(q_hat, up) if up != "z" else q_hat


# =========================================================================================
# Human3.6M
# =========================================================================================
@DATASETS.register("h36m")
def h36m(cfg) -> list[Sequence]:
    import h5py

    d = cfg.dataset
    root = _require_dir(Path(d.root), "Human3.6M root", "download Human3.6M (vision.imar.ro/human3.6m), process it "
                        "with h36m-fetch and set dataset.root (or OSDBENCH_H36M_ROOT) to the folder holding "
                        "processed/ and cameras.json")
    cam_path = root / "cameras.json"
    if not cam_path.exists():
        raise DataError(f"{cam_path}: file not found; write the camera extrinsics as "
                        '{"<camera id>": {"R": 3x3 world->camera, "T": [3] camera centre in world (mm)}}')
    cams = json.loads(cam_path.read_text())
    proc = _require_dir(root / "processed", "processed/ folder", "run h36m-fetch's process_all.py")
    seqs = []
    for subj_dir, split in _subjects(proc, cfg):
        for act_dir in sorted(p for p in subj_dir.iterdir() if p.is_dir()):
            action = act_dir.name.split("-")[0]
            if action in list(d.exclude_actions):
                continue
            annot = act_dir / "annot.h5"
            with h5py.File(annot, "r") as f:
                for fld in ("pose/3d-univ", "camera"):
                    if fld not in f:
                        raise DataError(f"{annot}: field '{fld}': missing (expected h36m-fetch's annot.h5)")
                pose = np.asarray(f["pose/3d-univ"], dtype=np.float64) / 1000.0
                camera = np.asarray(f["camera"])
            if pose.ndim != 3 or pose.shape[1:] != (32, 3):
                raise DataError(f"{annot}: field 'pose/3d-univ': expected shape (N, 32, 3), got {pose.shape}")
            for cam in sorted(set(camera.tolist())):
                if d.cameras and str(cam) not in [str(c) for c in d.cameras]:
                    continue
                if str(cam) not in cams:
                    raise DataError(f"{cam_path}: field '{cam}': camera missing")
                r = np.asarray(cams[str(cam)]["R"], dtype=np.float64)
                c_w = np.asarray(cams[str(cam)]["T"], dtype=np.float64).reshape(3) / 1000.0
                trace = Path(d.trace_root) / subj_dir.name / f"{act_dir.name}.{cam}.npz"
                q_hat = _world_observation(trace, r, c_w, "z")
                meta = {"name": f"{subj_dir.name}_{act_dir.name}_{cam}", "subject": subj_dir.name,
                        "action": action, "camera": str(cam), "source": "h36m", "split": split}
                seqs.append(_sequence(pose[camera == cam], H36M32_TO_OURS, q_hat, float(d.source_fps), meta,
                                      int(d.ik_iters), trace))
    if not seqs:
        raise DataError(f"{proc}: no sequence of the subjects {list(d.train_subjects) + list(d.test_subjects)}")
    return seqs


# =========================================================================================
# Fit3D and SportsPose
# =========================================================================================
def _extrinsics(path: Path, nested: bool) -> tuple[np.ndarray, np.ndarray]:
    if not path.exists():
        raise DataError(f"{path}: file not found (camera parameters)")
    p = json.loads(path.read_text())
    ext = p.get("extrinsics", p) if nested else p
    if "R" not in ext or "T" not in ext:
        raise DataError(f"{path}: field 'extrinsics.R/T': missing")
    return np.asarray(ext["R"], np.float64).reshape(3, 3), np.asarray(ext["T"], np.float64).reshape(3)


@DATASETS.register("fit3d")
def fit3d(cfg) -> list[Sequence]:
    d = cfg.dataset
    root = _require_dir(Path(d.root), "Fit3D root", "download Fit3D (fit3d.imar.ro) and set dataset.root "
                        "(or OSDBENCH_FIT3D_ROOT) to the folder holding the subject folders s03 ... s11")
    seqs = []
    for subj, split in _subjects(root, cfg):
        for jf in sorted((subj / "joints3d_25").glob("*.json")):
            action = jf.stem
            if action in list(d.exclude_actions):
                continue
            data = json.loads(jf.read_text())
            if "joints3d_25" not in data:
                raise DataError(f"{jf}: field 'joints3d_25': missing")
            pts = np.asarray(data["joints3d_25"], dtype=np.float64)
            if pts.ndim != 3 or pts.shape[1:] != (25, 3):
                raise DataError(f"{jf}: field 'joints3d_25': expected shape (T, 25, 3), got {pts.shape}")
            r, t_w = _extrinsics(subj / "camera_parameters" / str(d.camera) / f"{action}.json", nested=True)
            up = str(d.up_axis)
            trace = Path(d.trace_root) / subj.name / f"{action}.{d.camera}.npz"
            q_hat = _world_observation(trace, r, t_w, up)
            meta = {"name": f"{subj.name}_{action}", "subject": subj.name, "action": action,
                    "camera": str(d.camera), "source": "fit3d", "split": split}
            seqs.append(_sequence(_to_z_up(pts[:, :17], up), H36M17_TO_OURS, q_hat, float(d.source_fps), meta,
                                  int(d.ik_iters), trace))
    if not seqs:
        subjects = list(d.train_subjects) + list(d.test_subjects)
        raise DataError(f"{root}: no joints3d_25/*.json of the subjects {subjects}")
    return seqs


def _rotate_q(q: np.ndarray, up: str) -> np.ndarray:
    """Express a world-frame q whose world is y-up in our z-up world (root position and rotation)."""
    rot = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]) if up == "y" else np.eye(3)
    qt = torch.from_numpy(q)
    pos = state.root_position(qt).numpy() @ rot.T
    r = state.quat_to_matrix(state.root_quat(qt)).numpy()
    quat = state.matrix_to_quat(torch.from_numpy(rot @ r))
    return state.compose_q(torch.from_numpy(pos), quat, qt[:, state.JOINT_ANGLES]).numpy()


@DATASETS.register("sportspose")
def sportspose(cfg) -> list[Sequence]:
    d = cfg.dataset
    root = _require_dir(Path(d.root), "SportsPose root", "download SportsPose and set dataset.root (or "
                        "OSDBENCH_SPORTSPOSE_ROOT) to the folder holding the subject folders S02 ... S14")
    seqs = []
    for subj, split in _subjects(root, cfg):
        for act in sorted(p for p in subj.iterdir() if p.is_dir()):
            jf = act / "joints3d.npy"
            if not jf.exists():
                raise DataError(f"{jf}: file not found (expected (T, 17, 3) metres, world)")
            pts = np.load(jf).astype(np.float64)
            if pts.ndim != 3 or pts.shape[1:] != (17, 3):
                raise DataError(f"{jf}: field 'joints3d': expected shape (T, 17, 3), got {pts.shape}")
            r, t_w = _extrinsics(act / "camera.json", nested=False)
            up = str(d.up_axis)
            trace = Path(d.trace_root) / subj.name / f"{act.name}.npz"
            q_hat = _world_observation(trace, r, t_w, up)
            meta = {"name": f"{subj.name}_{act.name}", "subject": subj.name, "action": act.name,
                    "source": "sportspose", "split": split}
            seqs.append(_sequence(_to_z_up(pts, up), H36M17_TO_OURS, q_hat, float(d.source_fps), meta,
                                  int(d.ik_iters), trace))
    if not seqs:
        raise DataError(f"{root}: no sequences of the subjects {list(d.train_subjects) + list(d.test_subjects)}")
    return seqs


for _fn in (h36m, fit3d, sportspose):
    _fn.cacheable = True
