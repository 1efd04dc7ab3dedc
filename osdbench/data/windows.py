"""Resampling to a common rate, cutting fixed-length windows, and first-frame alignment."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation, Slerp

from osdbench.core import state

from .schema import Sequence, bone_log_scale, valid_mask


def interp_rows(dst_t: np.ndarray, src_t: np.ndarray, arr: np.ndarray) -> np.ndarray:
    """Rows of ``arr`` (T, ...) at times ``src_t`` -> (N, ...) at ``dst_t``, each value linearly interpolated
    (``np.interp`` per column)."""
    flat = arr.reshape(len(arr), -1)
    out = np.stack([np.interp(dst_t, src_t, flat[:, i]) for i in range(flat.shape[1])], 1)
    return out.reshape(len(dst_t), *arr.shape[1:])


def resample_q(q: np.ndarray, src_t: np.ndarray, dst_t: np.ndarray) -> np.ndarray:
    """States (T, 67) at times ``src_t`` -> at ``dst_t``: linear for positions and angles, slerp for the root."""
    lin = interp_rows(dst_t, src_t, q)
    quat = np.concatenate([q[:, state.ROOT_QUAT_XYZ], q[:, state.ROOT_QUAT_W]], 1)
    rot = Slerp(src_t, Rotation.from_quat(quat))(dst_t).as_quat()
    return state.with_root_quat(torch.from_numpy(lin), torch.from_numpy(rot)).numpy()


def resample(seq: Sequence, fps: float) -> Sequence:
    """Resample a sequence to ``fps``: exact decimation for integer ratios, else interpolation
    (linear for positions and angles, slerp for the root rotation, nearest for contacts)."""
    if abs(seq.fps - fps) < 1e-9:
        return seq
    ratio = seq.fps / fps
    if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
        k = int(round(ratio))
        sl = slice(0, None, k)
        return Sequence(seq.q[sl], seq.keypoints[sl], seq.observation[sl], seq.contacts[sl], fps, dict(seq.meta),
                        None if seq.valid is None else seq.valid[sl])
    src_t = np.arange(seq.n_frames) / seq.fps
    dst_t = np.arange(int(np.floor(src_t[-1] * fps)) + 1) / fps
    kp = interp_rows(dst_t, src_t, seq.keypoints)
    nearest = np.clip(np.round(dst_t * seq.fps).astype(int), 0, seq.n_frames - 1)
    return Sequence(resample_q(seq.q, src_t, dst_t), kp, resample_q(seq.observation, src_t, dst_t),
                    seq.contacts[nearest], fps, dict(seq.meta), None if seq.valid is None else seq.valid[nearest])


def align_first_frame(q: np.ndarray, *points: np.ndarray) -> tuple[np.ndarray, ...]:
    """Shift q (T, 67) (and keypoint arrays (T, K, 3)) horizontally so the first frame's root is at x=y=0.

    The vertical coordinate is kept: the ground plane stays at z = 0.
    """
    shift = np.zeros(3)
    shift[:2] = q[0, state.ROOT_POS][:2]
    q = q.copy()
    q[:, state.ROOT_POS] -= shift
    return (q,) + tuple(p - shift for p in points)


def align_recording(seq: Sequence) -> Sequence:
    """The paper's protocol (appendix C; the authors' ``data_gen.py``): the whole recording shifted so its
    first frame's root is at x = y = 0 (ground truth by its own root, the observation by its own), and the
    observation's height shifted to the ground truth's at frame 0."""
    q, kp = align_first_frame(seq.q, seq.keypoints)
    (obs,) = align_first_frame(seq.observation)
    obs[:, state.ROOT_HEIGHT] += q[0, state.ROOT_HEIGHT] - obs[0, state.ROOT_HEIGHT]
    return Sequence(q, kp, obs, seq.contacts, seq.fps, dict(seq.meta), seq.valid)


ALIGNMENTS = ("window", "recording")


def make_windows(seqs: list[Sequence], window: int, stride: int, align: str) -> dict[str, np.ndarray]:
    """Cut windows of ``window`` frames every ``stride`` frames.

    ``align``: ``window`` aligns each window at its own first frame (ground truth by its own first-frame
    root, the observation by its own; the height is kept); ``recording`` aligns each whole recording once
    (:func:`align_recording`) and then cuts it, so drift over the recording stays visible.
    Returns arrays: q (N, W, 67), keypoints (N, W, 26, 3), observation (N, W, 67), contacts (N, W, 2),
    valid (N, W), bone_log_scale (N, 26) (the sequence's own skeleton), seq_index (N,), start (N,).
    """
    if align not in ALIGNMENTS:
        raise ValueError(f"dataset.align must be one of {', '.join(ALIGNMENTS)}, got {align!r}")
    out = {k: [] for k in ("q", "keypoints", "observation", "contacts", "valid", "bone_log_scale", "seq_index",
                           "start")}
    for i, s in enumerate(seqs):
        bones = bone_log_scale(s.meta)
        if align == "recording":
            s = align_recording(s)
        valid = valid_mask(s)
        for st in range(0, s.n_frames - window + 1, stride):
            sl = slice(st, st + window)
            if align == "window":
                q, kp = align_first_frame(s.q[sl], s.keypoints[sl])
                (obs,) = align_first_frame(s.observation[sl])
            else:
                q, kp, obs = s.q[sl], s.keypoints[sl], s.observation[sl]
            out["q"].append(q)
            out["keypoints"].append(kp)
            out["observation"].append(obs)
            out["contacts"].append(s.contacts[sl])
            out["valid"].append(valid[sl])
            out["bone_log_scale"].append(bones)
            out["seq_index"].append(i)
            out["start"].append(st)
    if not out["q"]:
        raise ValueError(f"no sequence has {window} frames; lower dataset.window (longest: "
                         f"{max((s.n_frames for s in seqs), default=0)} frames)")
    return {k: np.stack(v) for k, v in out.items()}
