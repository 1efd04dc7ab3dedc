"""Real CMU motion capture, retargeted to the proxy character (dataset ``cmu``).

Source clips (``shared/data/mocap``, CMU Graphics Lab Motion Capture Database): 9 BVH files (B. Hahne's
31-joint conversions, 120 fps, CMU length units, Y up; frame 0 of the ``cmu_mb2010`` files is a synthetic
T-pose and is dropped) and 6 NVIDIA AMP-humanoid ``.npy`` clips (15 bodies, 60 fps, Z up). BVH files are
read with ``bvhio``; AMP clips with numpy (local quaternions xyzw + local translations).

Retargeting (``osdbench data retarget-cmu``): matched keypoints are resampled to 25 Hz and converted to
our frame (metres, z up, y forward), then the proxy's q (T, 67) and a per-clip, per-bone log scale are
fitted by the batched IK of ``ik.py``. The mean keypoint error after fitting (the retargeting residual) is
stored per clip. The result ships in the package (``assets/cmu_retargeted.npz``) with the CMU
acknowledgement and the source repositories' licence notices (``assets/CMU_NOTICE.txt``).

"The data used in this project was obtained from mocap.cs.cmu.edu. The database was created with
funding from NSF EIA-0196217."
"""

from __future__ import annotations

import json
import logging
import time
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from osdbench.core import state
from osdbench.plumbing.registry import DATASETS

from .contacts import contact_labels, ground_height
from .ik import fit_clip
from .windows import interp_rows
from .schema import DataError, Sequence

log = logging.getLogger("osdbench.data")
CMU_UNIT_M = 0.0564444  # 1 CMU ASF unit = 1/0.45 inch
FPS = 25.0
ASSET = "cmu_retargeted.npz"

# our keypoint index <- source joint name
BVH_MB2010 = {0: "Hips", 1: "LeftUpLeg", 2: "LeftLeg", 3: "LeftFoot", 4: "LeftToeBase", 6: "RightUpLeg",
              7: "RightLeg", 8: "RightFoot", 9: "RightToeBase", 12: "Spine1", 23: "Neck1", 24: "Head",
              14: "LeftArm", 15: "LeftForeArm", 16: "LeftHand", 19: "RightArm", 20: "RightForeArm",
              21: "RightHand"}
BVH_3DSMAX = {0: "Hips", 1: "LeftHip", 2: "LeftKnee", 3: "LeftAnkle", 4: "LeftToe", 6: "RightHip",
              7: "RightKnee", 8: "RightAnkle", 9: "RightToe", 12: "Chest2", 23: "Neck", 24: "Head",
              14: "LeftShoulder", 15: "LeftElbow", 16: "LeftWrist", 19: "RightShoulder", 20: "RightElbow",
              21: "RightWrist"}
AMP = {0: "pelvis", 1: "left_thigh", 2: "left_shin", 3: "left_foot", 6: "right_thigh", 7: "right_shin",
       8: "right_foot", 12: "torso", 23: "head", 14: "left_upper_arm", 15: "left_lower_arm", 16: "left_hand",
       19: "right_upper_arm", 20: "right_lower_arm", 21: "right_hand"}


def _resample_points(p: np.ndarray, fps_in: float, fps_out: float = FPS) -> np.ndarray:
    t_in = np.arange(len(p)) / fps_in
    t_out = np.arange(int(np.floor(t_in[-1] * fps_out)) + 1) / fps_out
    return interp_rows(t_out, t_in, p)


def read_bvh_keypoints(path: Path, drop_first: bool) -> tuple[np.ndarray, list[int], float]:
    """World joint positions of a BVH file -> (T, K, 3) in our frame (metres, z up), keypoint ids, fps."""
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    joints = {j[0].Name: j[0] for j in root.layout()}
    mapping = BVH_MB2010 if "LeftUpLeg" in joints else BVH_3DSMAX
    missing = [n for n in mapping.values() if n not in joints]
    if missing:
        raise DataError(f"{path}: field 'HIERARCHY': joints {missing} not found; expected the Hahne CMU "
                        "31-joint skeleton (MotionBuilder or 3dsMax naming)")
    n_frames = len(root.Keyframes)
    frames = range(1 if drop_first else 0, n_frames)
    ids = sorted(mapping)
    pos = np.empty((len(frames), len(ids), 3))
    for i, f in enumerate(frames):
        root.loadPose(f)
        pos[i] = [np.asarray(joints[mapping[k]].PositionWorld, dtype=np.float64) for k in ids]
    fps = 120.0
    pos *= CMU_UNIT_M
    ours = np.stack([-pos[..., 0], pos[..., 2], pos[..., 1]], -1)  # BVH Y up, faces +Z -> z up, y forward
    return ours, ids, fps


def read_amp_keypoints(path: Path) -> tuple[np.ndarray, list[int], float]:
    """NVIDIA poselib SkeletonMotion .npy -> world body positions (T, K, 3) (already z up, metres)."""
    from scipy.spatial.transform import Rotation

    d = np.load(path, allow_pickle=True).item()
    names = list(d["skeleton_tree"]["node_names"])
    parents = np.asarray(d["skeleton_tree"]["parent_indices"]["arr"])
    local_t = np.asarray(d["skeleton_tree"]["local_translation"]["arr"], dtype=np.float64)
    rot = np.asarray(d["rotation"]["arr"], dtype=np.float64)  # (T, 15, 4) xyzw
    root_t = np.asarray(d["root_translation"]["arr"], dtype=np.float64)
    t, nb = rot.shape[:2]
    g_rot = [None] * nb
    g_pos = np.zeros((t, nb, 3))
    for b in range(nb):
        r = Rotation.from_quat(rot[:, b])
        if parents[b] < 0:
            g_rot[b], g_pos[:, b] = r, root_t
        else:
            p = parents[b]
            g_rot[b] = g_rot[p] * r
            g_pos[:, b] = g_pos[:, p] + g_rot[p].apply(local_t[b])
    ids = sorted(AMP)
    pos = g_pos[:, [names.index(AMP[k]) for k in ids]]
    return pos, ids, float(d["fps"])  # the heading is free: the root rotation is fitted


def retarget(mocap_root: Path, out_path: Path, iters: int = 600) -> list[dict]:
    """Retarget every clip of ``mocap_root`` (its manifest.json) and write the package asset."""
    manifest = json.loads((mocap_root / "manifest.json").read_text())
    seqs, report = [], []
    for entry in manifest:
        path = mocap_root / entry["file"]
        t0 = time.perf_counter()
        if entry["format"] == "BVH":
            pts, ids, fps = read_bvh_keypoints(path, bool(entry.get("first_frame_is_synthetic_tpose")))
        else:
            pts, ids, fps = read_amp_keypoints(path)
        pts = _resample_points(pts, fps)
        q, kp, scales, resid = fit_clip(pts, ids, iters)
        ground = np.array([0.0, 0.0, ground_height(kp)])
        qt = torch.from_numpy(q)
        q = state.compose_q(state.root_position(qt) - torch.from_numpy(ground), state.root_quat(qt),
                            qt[:, state.JOINT_ANGLES]).numpy()
        kp = kp - ground
        name = Path(entry["file"]).stem
        meta = {"name": name, "subject": entry.get("cmu", name), "action": entry.get("kind", ""),
                "source": entry["file"], "residual_mm": round(resid * 1000, 1), "split": "test",
                "bone_log_scale": [round(float(s), 4) for s in scales]}
        seqs.append(Sequence(q, kp, q.copy(), contact_labels(kp), FPS, meta))
        report.append({"clip": entry["file"], "frames_25hz": len(q), "residual_mm": meta["residual_mm"],
                       "seconds": round(time.perf_counter() - t0, 1)})
        log.info("%s: %d frames, residual %.1f mm", entry["file"], len(q), resid * 1000)
    from .schema import save_sequences

    save_sequences(out_path, seqs)
    return report


def asset_path() -> Path:
    return Path(str(resources.files("osdbench.data") / "assets" / ASSET))


def _split_of(name: str, test_clips) -> str:
    return "test" if test_clips == "all" or name in test_clips else "train"


@DATASETS.register("cmu")
def cmu(cfg) -> list[Sequence]:
    """The shipped retargeted clips with a TRACE-like observation (seeded per clip).

    ``dataset.test_clips``: ``all`` (default: every clip is a test clip, an out-of-domain test set) or a
    list of clip names (those test, the others train: a model trained on real motion, tested on held-out
    clips). ``dataset.train_draws``: independent observation draws per training clip (each its own
    sequence, ``<name>~<k>``; the test clips get one)."""
    from omegaconf import OmegaConf

    from . import observation as obs_model
    from .schema import load_sequences

    path = asset_path()
    if not path.exists():
        raise DataError(f"{path}: file not found; regenerate it with `osdbench data retarget-cmu` from "
                        "shared/data/mocap (the CMU clips)")
    ocfg = OmegaConf.to_container(cfg.observation, resolve=True)
    seqs = load_sequences(path)
    test_clips = cfg.dataset.test_clips
    test_clips = test_clips if test_clips == "all" else [str(c) for c in test_clips]
    names = [s.meta["name"] for s in seqs]
    unknown = [] if test_clips == "all" else [c for c in test_clips if c not in names]
    if unknown:
        raise DataError(f"dataset.test_clips: unknown clip(s) {', '.join(unknown)}; the shipped clips are "
                        f"{', '.join(names)} (or `all`)")
    draws = int(cfg.dataset.train_draws)
    rng = np.random.default_rng(int(cfg.dataset.seed))
    out = []
    for s in seqs:
        split = _split_of(s.meta["name"], test_clips)
        # every clip's first draw takes the seed `test_clips: all` gives it (a held-out clip's observation is the
        # one the all-test benchmark scores); extra training draws derive from it
        first = int(rng.integers(1 << 62))
        for k in range(draws if split == "train" else 1):
            gen = np.random.default_rng(first if k == 0 else [first, k])
            obs, cam = obs_model.observe(s.q, gen, s.fps, ocfg, keypoints=s.keypoints)
            seq = s if k == 0 else Sequence(s.q, s.keypoints, obs, s.contacts, s.fps, dict(s.meta))
            seq.observation, seq.valid = obs, cam.pop("valid", None)
            seq.meta.update(cam, split=split)
            if k:
                seq.meta["name"] = f"{s.meta['name']}~{k}"
            out.append(seq)
    return out


cmu.cacheable = True
