"""A parametrised TRACE-like observation model: ground-truth q -> noisy kinematics input q-hat.

For datasets without a real video estimator. Error sources (all parameters in
``configs/observation/trace_like.yaml``; calibrated by ``osdbench data calibrate``):

* a static camera per sequence (pose stored in the sequence metadata), looking at the subject;
* a slowly drifting root error along the camera's optical axis (monocular depth) and a smaller one
  perpendicular to it;
* per-joint white jitter on joint angles and root position;
* a slowly varying per-joint angle bias (systematic pose error, what survives Procrustes);
* bursts of ~10 frames of large, correlated errors on one limb chain (self-occlusion);
* a floating offset above the ground;
* root-rotation noise and occasional root-rotation failures (a wrong heading for a few frames).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d

from osdbench import state
from osdbench.simulators.skeleton import JOINT_NAMES

CHAINS = {
    "l_leg": ["l_hip", "l_knee", "l_ankle"],
    "r_leg": ["r_hip", "r_knee", "r_ankle"],
    "l_arm": ["l_collar", "l_shoulder", "l_elbow", "l_wrist"],
    "r_arm": ["r_collar", "r_shoulder", "r_elbow", "r_wrist"],
    "torso": ["spine", "thorax", "neck", "head"],
}
_JIDX = {n: i for i, n in enumerate(JOINT_NAMES)}


def smooth_noise(rng: np.random.Generator, shape: tuple, timescale_frames: float) -> np.ndarray:
    """Zero-mean, unit-std Gaussian noise correlated over ``timescale_frames`` along axis 0."""
    white = rng.normal(size=shape)
    if timescale_frames <= 0.5:
        return white
    sm = gaussian_filter1d(white, sigma=timescale_frames, axis=0, mode="reflect", truncate=4.0)
    # std of unit white noise after a Gaussian kernel of width s: (2 sqrt(pi) s)^(-1/2) (not the sample
    # std, which is tiny for short sequences and would blow the noise up)
    return sm * np.sqrt(2.0 * np.sqrt(np.pi) * timescale_frames)


def _events(rng, n_frames: int, rate_per_frame: float, length: int) -> list[int]:
    """Start frames of Poisson events."""
    n = rng.poisson(rate_per_frame * n_frames)
    return sorted(rng.integers(0, max(1, n_frames - 1), size=n).tolist())


def camera_pose(rng: np.random.Generator, target: np.ndarray, distance, height):
    """A camera on a circle around ``target`` (3,): returns (position (3,), unit optical axis (3,))."""
    ang = rng.uniform(-np.pi, np.pi)
    d = rng.uniform(*distance)
    pos = np.array([target[0] + d * np.cos(ang), target[1] + d * np.sin(ang), rng.uniform(*height)])
    axis = np.array([target[0], target[1], 0.9]) - pos
    return pos, axis / np.linalg.norm(axis)


def observe(q: np.ndarray, rng: np.random.Generator, fps: float, cfg) -> tuple[np.ndarray, dict]:
    """Apply the observation model to a ground-truth trajectory.

    Args:
        q: (T, 67) ground truth.
        rng: the per-sequence generator (deterministic datasets pass a seeded one).
        fps: frame rate of ``q`` (time constants in the config are seconds).
        cfg: the ``observation`` config (mapping with the keys of trace_like.yaml).
    Returns:
        (q_hat (T, 67), camera metadata dict).
    """
    t = q.shape[0]
    qt = torch.from_numpy(q)
    pos = q[:, state.ROOT_POS].copy()
    cam_pos, axis = camera_pose(rng, pos[0], cfg["camera_distance"], cfg["camera_height"])
    axis_h = np.array([axis[0], axis[1], 0.0])
    axis_h /= np.linalg.norm(axis_h)
    perp = np.array([-axis_h[1], axis_h[0], 0.0])

    # root translation: depth drift along the optical axis, lateral drift, jitter, floating
    depth = cfg["depth_drift"] * smooth_noise(rng, (t,), cfg["depth_drift_timescale"] * fps)
    lateral = cfg["lateral_drift"] * smooth_noise(rng, (t,), cfg["depth_drift_timescale"] * fps)
    pos = pos + depth[:, None] * axis + lateral[:, None] * perp
    pos = pos + cfg["root_jitter"] * rng.normal(size=(t, 3))
    floating = cfg["float_height"] * (1.0 + 0.5 * smooth_noise(rng, (t,), 2.0 * fps))
    pos[:, 2] += np.abs(floating)

    # root rotation: noise and failures (a wrong heading for a few frames)
    rot_noise = cfg["root_rot_noise"] * (0.5 * rng.normal(size=(t, 3)) + smooth_noise(rng, (t, 3), 0.5 * fps))
    failure = np.zeros((t, 3))
    for s in _events(rng, t, cfg["root_flip_rate"] / fps, cfg["root_flip_frames"]):
        length = int(cfg["root_flip_frames"])
        w = np.hanning(length + 2)[1:-1]
        e = min(t, s + length)
        failure[s:e, 2] += rng.choice([-1, 1]) * rng.uniform(0.6, 1.4) * w[: e - s]
    dquat = state.quat_exp(torch.from_numpy(rot_noise + failure))
    quat = state.quat_normalize(state.quat_mul(dquat, state.root_quat(qt))).numpy()

    # joint angles: jitter, slowly varying bias, occlusion bursts
    ang = q[:, state.JOINT_ANGLES].reshape(t, 20, 3).copy()
    ang += cfg["jitter"] * rng.normal(size=ang.shape)
    ang += cfg["pose_bias"] * smooth_noise(rng, ang.shape, cfg["pose_bias_timescale"] * fps)
    names = list(CHAINS)
    length = max(2, int(round(cfg["burst_frames"] * fps / 25.0)))
    for s in _events(rng, t, cfg["burst_rate"] / fps, length):
        chain = CHAINS[names[rng.integers(len(names))]]
        w = np.hanning(length + 2)[1:-1]
        e = min(t, s + length)
        direction = rng.normal(size=(len(chain), 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        for j, d in zip(chain, direction):
            ang[s:e, _JIDX[j]] += cfg["burst_magnitude"] * d * w[: e - s, None]

    q_hat = state.compose_q(torch.from_numpy(pos), torch.from_numpy(quat), torch.from_numpy(ang)).numpy()
    return q_hat, {"camera_position": cam_pos.tolist(), "camera_axis": axis.tolist()}
