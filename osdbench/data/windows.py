"""Resampling to a common rate, cutting fixed-length windows, and first-frame alignment."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation, Slerp

from osdbench import state

from .schema import Sequence


def _resample_q(q: np.ndarray, src_t: np.ndarray, dst_t: np.ndarray) -> np.ndarray:
    lin = np.stack([np.interp(dst_t, src_t, q[:, i]) for i in range(q.shape[1])], 1)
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
        return Sequence(seq.q[sl], seq.keypoints[sl], seq.observation[sl], seq.contacts[sl], fps, dict(seq.meta))
    src_t = np.arange(seq.n_frames) / seq.fps
    dst_t = np.arange(int(np.floor(src_t[-1] * fps)) + 1) / fps
    kp = np.stack([np.stack([np.interp(dst_t, src_t, seq.keypoints[:, j, a]) for a in range(3)], -1)
                   for j in range(seq.keypoints.shape[1])], 1)
    nearest = np.clip(np.round(dst_t * seq.fps).astype(int), 0, seq.n_frames - 1)
    return Sequence(_resample_q(seq.q, src_t, dst_t), kp, _resample_q(seq.observation, src_t, dst_t),
                    seq.contacts[nearest], fps, dict(seq.meta))


def align_first_frame(q: np.ndarray, *points: np.ndarray) -> tuple[np.ndarray, ...]:
    """Shift q (T, 67) (and keypoint arrays (T, K, 3)) horizontally so the first frame's root is at x=y=0.

    The vertical coordinate is kept: the ground plane stays at z = 0.
    """
    shift = np.zeros(3)
    shift[:2] = q[0, state.ROOT_POS][:2]
    q = q.copy()
    q[:, state.ROOT_POS] -= shift
    return (q,) + tuple(p - shift for p in points)


def make_windows(seqs: list[Sequence], window: int, stride: int) -> dict[str, np.ndarray]:
    """Cut windows of ``window`` frames every ``stride`` frames; each window is aligned at its first frame.

    Returns arrays: q (N, W, 67), keypoints (N, W, 26, 3), observation (N, W, 67), contacts (N, W, 2),
    seq_index (N,), start (N,). Ground truth is aligned by its own first-frame root, the observation by
    its own (paper appendix C: "aligned at the origin in the first time step").
    """
    out = {k: [] for k in ("q", "keypoints", "observation", "contacts", "seq_index", "start")}
    for i, s in enumerate(seqs):
        for st in range(0, s.n_frames - window + 1, stride):
            sl = slice(st, st + window)
            q, kp = align_first_frame(s.q[sl], s.keypoints[sl])
            (obs,) = align_first_frame(s.observation[sl])
            out["q"].append(q)
            out["keypoints"].append(kp)
            out["observation"].append(obs)
            out["contacts"].append(s.contacts[sl])
            out["seq_index"].append(i)
            out["start"].append(st)
    if not out["q"]:
        raise ValueError(f"no sequence has {window} frames; lower dataset.window (longest: "
                         f"{max((s.n_frames for s in seqs), default=0)} frames)")
    return {k: np.stack(v) for k, v in out.items()}
