"""A parametrised TRACE-like observation model: ground-truth q -> noisy kinematics input q-hat.

For datasets without a real video estimator. All parameters are in ``configs/observation/trace_like.yaml``
(calibrated by ``osdbench data calibrate``). The error has a **systematic** part, the same rule for every
sequence and so learnable from training data, and a **random** part:

systematic
* ``definition_offset``: a fixed per-joint angle offset (RMS, rad), one draw for the whole benchmark
  (``definition_seed``): the estimator's joints are another skeleton's (SMPL joints regressed to Human3.6M
  ones), so its angles differ from the proxy's by a constant;
* ``mean_pose_shrinkage``: each joint angle loses this fraction of its deviation from the mean pose
  (standing, arms hanging): regression toward the mean training pose, under-extended limbs;
* ``motion_lag``: a causal first-order lag (time constant, s) on the joint angles: the damped motion of a
  temporal estimator;
* ``depth_scale_gain``: the estimator assumes an average body, so a subject of bone scale s is placed at
  distance d / s**gain along the camera ray (the monocular scale ambiguity; s is the subject's summed bone
  length over the average's, :func:`osdbench.data.schema.overall_bone_scale`). It is applied last: the
  estimator puts the feet against its own ground, and the whole scene then sits at the wrong depth;
* ``occluded_limb_share``: the share of occlusion bursts that hit the limb on the side turned away from the
  camera (the rest hit a random chain);
* ``ground_snap``: the estimator sees the feet against the ground: this fraction of the lowest foot point's
  height error is removed by the root height (smoothed over ``ground_snap_timescale``), and ``foot_snap``
  of each foot's own, where the ground-truth foot is near the ground, by the smallest change of its leg's
  angles: feet near, not on, the ground; ``float_height`` then lifts the body (mean offset above it);

random
* a static camera per sequence (pose stored in the sequence metadata), looking at the subject;
* a slowly drifting root error along the camera's optical axis (monocular depth) and a smaller one
  perpendicular to it, white depth noise along the optical axis (``depth_jitter``) and white root noise;
* per-joint white jitter on joint angles and a slowly varying per-joint angle bias, isotropic
  (``pose_bias``) and along the camera's depth (``depth_pose_error``: each bone swings toward or away from
  the camera about the axis that keeps its image, the ambiguity a single view leaves);
* bursts of ~10 frames of large, correlated errors on one limb chain (self-occlusion);
* root-rotation noise and occasional root-rotation failures (a wrong heading for a few frames);

domain randomisation (``randomize``: ``configs/observation/randomized.yaml``)
* each sequence draws its own estimator: every noise scale named in ``randomize.keys`` is multiplied by one
  per-sequence intensity and one factor per key (both log-uniform over their ranges; shares clipped to 1),
  and ``definition_seed`` is drawn per sequence, so the systematic part differs from one sequence to the next
  and a model trained on it cannot learn one estimator's bias (:func:`randomized`);

missing frames
* ``dropout_rate`` of the frames lost in bursts of ``dropout_burst`` frames (:func:`dropout_mask`): there the
  observation holds the last observed value and the sequence's ``valid`` mask is 0, as the real loaders
  mark TRACE's missing detections; the loop then predicts without a Kalman update.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from osdbench.core import state
from osdbench.core.metrics import FOOT_POINTS
from osdbench.core.skeleton import CONTACT_KEYPOINTS, JOINT_KEYPOINT, JOINT_NAMES, KEYPOINT_PARENTS, Skeleton
from osdbench.data.schema import held_source
from osdbench.simulators.kinematics import forward_kinematics

CHAINS = {
    "l_leg": ["l_hip", "l_knee", "l_ankle"],
    "r_leg": ["r_hip", "r_knee", "r_ankle"],
    "l_arm": ["l_collar", "l_shoulder", "l_elbow", "l_wrist"],
    "r_arm": ["r_collar", "r_shoulder", "r_elbow", "r_wrist"],
    "torso": ["spine", "thorax", "neck", "head"],
}
_JIDX = {n: i for i, n in enumerate(JOINT_NAMES)}
#: the observation model's rules (not its parameters): part of a built dataset's cache key, raised whenever
#: this module changes what a given config draws (2: the scale ambiguity after the feet are put on the ground,
#: and read on every dataset)
RULES_VERSION = 2
#: keys of the observation config every version of the model needs (older configs lack the systematic ones)
SYSTEMATIC_DEFAULTS = {"definition_offset": 0.0, "definition_seed": 0, "mean_pose_shrinkage": 0.0,
                       "motion_lag": 0.0, "depth_scale_gain": 0.0, "depth_jitter": 0.0,
                       "occluded_limb_share": 0.0, "ground_snap": 0.0, "ground_snap_timescale": 0.3,
                       "depth_pose_error": 0.0, "foot_snap": 0.0, "dropout_rate": 0.0, "dropout_burst": 5,
                       "randomize": None}
#: keys that are shares (a fraction of an error removed or kept): a randomised value is clipped to 1
SHARES = ("occluded_limb_share", "ground_snap", "foot_snap", "mean_pose_shrinkage")


def scored_skeleton(cfg) -> str:
    """``model.skeleton`` of a root config (subject | average): the bones the poses are scored with, which the
    observation model snaps the feet on (``average`` for configs written before the key existed)."""
    model = cfg.get("model") or {}
    return str(model.get("skeleton", "average"))


def _log_uniform(rng: np.random.Generator, bounds, size=None):
    lo, hi = (float(b) for b in bounds)
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size=size))


def randomized(cfg: dict, rng: np.random.Generator) -> dict:
    """This sequence's observation parameters under ``cfg["randomize"]`` (domain randomisation): each key of
    ``randomize.keys`` times ``intensity * factor`` (the intensity one log-uniform draw over
    ``randomize.intensity`` for the sequence, the factor one over ``randomize.per_key`` for each key; shares
    clipped to 1), and with ``randomize.definition_seed`` a fixed offset of its own. Draws nothing when
    ``randomize`` is empty, so a config without it observes exactly as before."""
    spec = cfg.get("randomize")
    if not spec:
        return cfg
    out = dict(cfg)
    intensity = _log_uniform(rng, spec["intensity"])
    keys = list(spec["keys"])
    unknown = [k for k in keys if not isinstance(cfg.get(k), (int, float)) or isinstance(cfg.get(k), bool)]
    if unknown:
        raise ValueError(f"observation.randomize.keys: {', '.join(map(repr, unknown))} not a numeric key of the "
                         "observation config; name keys of configs/observation/trace_like.yaml")
    factors = _log_uniform(rng, spec["per_key"], size=len(keys))
    for k, f in zip(keys, factors):
        out[k] = float(cfg[k]) * intensity * f
        if k in SHARES:
            out[k] = min(out[k], 1.0)
    if spec.get("definition_seed"):
        out["definition_seed"] = int(rng.integers(1 << 31))
    return out


def mean_pose() -> np.ndarray:
    """(20, 3) joint angles of the mean pose the estimator regresses toward: standing, arms hanging
    (shoulders lowered 1.35 rad, elbows flexed 0.25 rad, as the synthetic motions' relaxed arms)."""
    ang = np.zeros((len(JOINT_NAMES), 3))
    for side, sgn in (("l", -1.0), ("r", 1.0)):
        ang[_JIDX[f"{side}_shoulder"], 2] = sgn * 1.35
        ang[_JIDX[f"{side}_elbow"], 0] = sgn * 0.25
    return ang


def definition_offset(rms: float, seed: int) -> np.ndarray:
    """(20, 3) fixed angle offset of the estimator's joint definitions: RMS ``rms`` rad, one draw per seed."""
    return rms * np.random.default_rng(int(seed)).normal(size=(len(JOINT_NAMES), 3))


def causal_lag(x: np.ndarray, time_constant_frames: float) -> np.ndarray:
    """First-order causal low-pass along axis 0 (starts at x[0]): y_t = y_{t-1} + a (x_t - y_{t-1})."""
    if time_constant_frames <= 0:
        return x
    a = 1.0 - np.exp(-1.0 / time_constant_frames)
    flat = x.reshape(x.shape[0], -1)
    y, _ = lfilter([a], [1.0, a - 1.0], flat, axis=0, zi=(1.0 - a) * flat[:1])
    return y.reshape(x.shape)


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


def _lowest_foot(q: np.ndarray, offsets: torch.Tensor) -> np.ndarray:
    """(T,) height of the lowest of the 6 foot contact points of q (T, 67) under ``offsets``."""
    kp = forward_kinematics(torch.from_numpy(q), offsets).numpy()
    return kp[:, FOOT_POINTS, 2].min(-1)


_CHILDREN = [[c for c, par in enumerate(KEYPOINT_PARENTS) if par == k] for k in range(len(KEYPOINT_PARENTS))]


def depth_ambiguous_angles(q: np.ndarray, cam_pos: np.ndarray, delta: np.ndarray, offsets: torch.Tensor) -> np.ndarray:
    """Joint-angle changes (T, 20, 3) that swing each bone by ``delta`` (T, 20) rad toward or away from the
    camera: about the world axis perpendicular to the bone and to the camera ray, so the bone's image (its 2D
    projection) is unchanged to first order, which is the error a monocular estimator cannot see.

    The world rotation about that axis is taken into the joint's parent frame and mapped to Z-X-Y Euler rates
    by the first-order relation omega = [e_z, Rz(a) e_x, Rz(a) Rx(b) e_y] [da, db, dc] (ridge-regularised
    near cos b = 0).
    """
    kp, rot = forward_kinematics(torch.from_numpy(q), offsets, return_rotations=True)
    kp, rot = kp.numpy(), rot.numpy()
    joint_kp = np.asarray(JOINT_KEYPOINT)
    bone = np.stack([kp[:, _CHILDREN[k]].mean(1) - kp[:, k] for k in joint_kp], 1)  # (T, 20, 3)
    ray = kp[:, joint_kp] - cam_pos
    axis = np.cross(bone, ray)
    axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-9)
    parent_rot = rot[:, [KEYPOINT_PARENTS[k] for k in joint_kp]]  # (T, 20, 3, 3)
    omega = np.einsum("tjki,tjk->tji", parent_rot, axis) * delta[..., None]  # in the parent frame
    ang = q[:, state.JOINT_ANGLES].reshape(len(q), -1, 3)
    ca, sa, cb, sb = np.cos(ang[..., 0]), np.sin(ang[..., 0]), np.cos(ang[..., 1]), np.sin(ang[..., 1])
    zero, one = np.zeros_like(ca), np.ones_like(ca)
    e = np.stack([np.stack([zero, zero, one], -1), np.stack([ca, sa, zero], -1),
                  np.stack([-sa * cb, ca * cb, sb], -1)], -1)  # (T, 20, 3, 3), columns as above
    et = np.swapaxes(e, -1, -2)
    return np.linalg.solve(et @ e + 1e-4 * np.eye(3), (et @ omega[..., None]))[..., 0]


_LEG_JOINTS = (("l_hip", "l_knee", "l_ankle"), ("r_hip", "r_knee", "r_ankle"))


def plant_feet(q_hat: np.ndarray, gt_keypoints: np.ndarray, share: float, offsets: torch.Tensor,
               near: float = 0.05, far: float = 0.15, iterations: int = 2) -> np.ndarray:
    """Per foot, remove ``share`` of its lowest point's height error by the smallest change of that leg's
    hip, knee and ankle angles (a Gauss-Newton step on the finite-difference Jacobian, ``iterations``
    times), where the ground-truth foot is near the ground: full weight below ``near`` metres, none above
    ``far`` (the estimator sees a foot on the ground in the image, not one in the air).

    q_hat (T, 67), gt_keypoints (T, 26, 3) -> (T, 67).
    """
    q_hat = q_hat.copy()
    eps = 1e-4
    for foot, joints in enumerate(_LEG_JOINTS):
        points = list(CONTACT_KEYPOINTS[foot])
        cols = [6 + 3 * _JIDX[j] + a for j in joints for a in range(3)]  # this leg's 9 angles in q
        h_gt = gt_keypoints[:, points, 2].min(-1)
        w = share * np.clip((far - h_gt) / (far - near), 0.0, 1.0)
        for _ in range(iterations):
            probes = np.repeat(q_hat[None], len(cols) + 1, 0)  # (10, T, 67): the pose and 9 nudged ones
            probes[np.arange(1, len(cols) + 1), :, cols] += eps
            z = forward_kinematics(torch.from_numpy(probes), offsets, keypoints=tuple(points)).numpy()[..., 2]
            low = z[0].argmin(-1)  # (T,): the lowest point of the un-nudged pose
            h = np.take_along_axis(z, np.broadcast_to(low[None, :, None], (len(z), len(low), 1)), -1)[..., 0]
            jac = (h[1:] - h[0]).T / eps  # (T, 9)
            err = h[0] - h_gt
            step = -(w * err / np.maximum((jac**2).sum(-1), 1e-6))[:, None] * jac
            q_hat[:, cols] += step
    return q_hat


def dropout_mask(rng: np.random.Generator, n_frames: int, fps: float, rate: float, burst_frames: float) -> np.ndarray:
    """(T,) float 0/1 mask of observed frames: the estimator loses the subject in bursts of mean length
    ``burst_frames`` (at 25 Hz, geometric lengths) covering about ``rate`` of the frames; frame 0 is always
    observed (the loop starts from it). No random draw at all when ``rate`` is 0."""
    valid = np.ones(n_frames)
    if rate <= 0 or n_frames < 2:
        return valid
    mean_len = max(1.0, float(burst_frames) * fps / 25.0)
    target = int(round(min(rate, 0.95) * (n_frames - 1)))
    while (valid[1:] == 0).sum() < target:
        start = int(rng.integers(1, n_frames))
        length = int(rng.geometric(1.0 / mean_len))
        valid[start: start + length] = 0.0
    return valid


def _occluded_chain(quat_xyzw: np.ndarray, root: np.ndarray, cam_pos: np.ndarray, rng) -> str:
    """The leg or arm on the side of the body turned away from the camera at one frame."""
    right = Rotation.from_quat(quat_xyzw).apply([1.0, 0.0, 0.0])  # the body's +x points to its right
    far = "l" if np.dot(right, cam_pos - root) > 0 else "r"
    return f"{far}_{'leg' if rng.random() < 0.5 else 'arm'}"


def scale_displacement(root: np.ndarray, cam_pos: np.ndarray, bone_scale: float, gain: float) -> np.ndarray:
    """(T, 3) root displacement of the monocular scale ambiguity: a body of bone scale s at distance d from
    the camera is placed at d / s**gain along the same ray (root (T, 3), cam_pos (3,)). After the paper's
    first-frame alignment what stays is the motion scaled by s**-gain: a small subject's steps look long."""
    return (root - cam_pos) * (float(bone_scale) ** (-float(gain)) - 1.0)


def observe(q: np.ndarray, rng: np.random.Generator, fps: float, cfg, keypoints: np.ndarray | None = None,
            bone_scale: float = 1.0, scored_bones: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Apply the observation model to a ground-truth trajectory.

    Args:
        q: (T, 67) ground truth.
        rng: the per-sequence generator (deterministic datasets pass a seeded one).
        fps: frame rate of ``q`` (time constants in the config are seconds).
        cfg: the ``observation`` config (mapping with the keys of trace_like.yaml; with ``randomize``, this
            sequence's parameters are drawn first: :func:`randomized`).
        keypoints: (T, 26, 3) ground-truth keypoints (the subject's own bones); by ``scored_bones`` when not
            given. Only ``ground_snap`` and ``foot_snap`` read them.
        bone_scale: the subject's bone scale (``depth_scale_gain`` places it at distance d / s**gain).
        scored_bones: (26, 3) bone offsets the output is scored with (``model.skeleton``: the subject's own,
            or the average proxy's when None); the feet are snapped, and bones swung, on these.
    Returns:
        (q_hat (T, 67), camera metadata dict).
    """
    cfg = randomized({**SYSTEMATIC_DEFAULTS, **dict(cfg)}, rng)
    t = q.shape[0]
    qt = torch.from_numpy(q)
    pos = q[:, state.ROOT_POS].copy()
    cam_pos, axis = camera_pose(rng, pos[0], cfg["camera_distance"], cfg["camera_height"])
    axis_h = np.array([axis[0], axis[1], 0.0])
    axis_h /= np.linalg.norm(axis_h)
    perp = np.array([-axis_h[1], axis_h[0], 0.0])

    # root translation: depth drift along the optical axis, lateral drift, depth and root jitter (random); the
    # scale ambiguity (systematic) comes last, after the feet are put against the ground (below)
    depth = cfg["depth_drift"] * smooth_noise(rng, (t,), cfg["depth_drift_timescale"] * fps)
    depth = depth + cfg["depth_jitter"] * rng.normal(size=t)
    lateral = cfg["lateral_drift"] * smooth_noise(rng, (t,), cfg["depth_drift_timescale"] * fps)
    pos = pos + depth[:, None] * axis + lateral[:, None] * perp
    pos = pos + cfg["root_jitter"] * rng.normal(size=(t, 3))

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

    # joint angles: systematic (joint definitions, regression to the mean pose, lag), then jitter, slowly
    # varying bias and occlusion bursts
    ang = q[:, state.JOINT_ANGLES].reshape(t, 20, 3).copy()
    scored = torch.from_numpy(Skeleton.scaled(1.0).offsets if scored_bones is None else np.asarray(scored_bones))
    if cfg["depth_pose_error"] > 0:
        delta = cfg["depth_pose_error"] * smooth_noise(rng, (t, 20), cfg["pose_bias_timescale"] * fps)
        ang += depth_ambiguous_angles(q, cam_pos, delta, scored)
    rest = mean_pose()
    ang = ang - cfg["mean_pose_shrinkage"] * (ang - rest)
    ang = causal_lag(ang, cfg["motion_lag"] * fps)
    ang = ang + definition_offset(cfg["definition_offset"], cfg["definition_seed"])
    ang += cfg["jitter"] * rng.normal(size=ang.shape)
    ang += cfg["pose_bias"] * smooth_noise(rng, ang.shape, cfg["pose_bias_timescale"] * fps)
    names = list(CHAINS)
    true_quat = state.root_quat(qt).numpy()
    length = max(2, int(round(cfg["burst_frames"] * fps / 25.0)))
    for s in _events(rng, t, cfg["burst_rate"] / fps, length):
        if rng.random() < cfg["occluded_limb_share"]:
            chain = CHAINS[_occluded_chain(true_quat[s], q[s, state.ROOT_POS], cam_pos, rng)]
        else:
            chain = CHAINS[names[rng.integers(len(names))]]
        w = np.hanning(length + 2)[1:-1]
        e = min(t, s + length)
        direction = rng.normal(size=(len(chain), 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        for j, d in zip(chain, direction):
            ang[s:e, _JIDX[j]] += cfg["burst_magnitude"] * d * w[: e - s, None]

    q_hat = state.compose_q(torch.from_numpy(pos), torch.from_numpy(quat), torch.from_numpy(ang)).numpy()

    # feet against the ground: remove a share of the lowest foot point's height error (on the bones the
    # estimator's output is scored with), then float the body above the ground
    if cfg["ground_snap"] > 0:
        if keypoints is None:
            keypoints = forward_kinematics(qt, scored).numpy()
        err = _lowest_foot(q_hat, scored) - keypoints[:, FOOT_POINTS, 2].min(-1)
        sigma = cfg["ground_snap_timescale"] * fps
        if sigma > 0.5:
            err = gaussian_filter1d(err, sigma=sigma, mode="nearest")
        q_hat[:, state.ROOT_HEIGHT] -= cfg["ground_snap"] * err
    if cfg["foot_snap"] > 0:
        if keypoints is None:
            keypoints = forward_kinematics(qt, scored).numpy()
        q_hat = plant_feet(q_hat, keypoints, cfg["foot_snap"], scored)
    floating = cfg["float_height"] * (1.0 + 0.5 * smooth_noise(rng, (t,), 2.0 * fps))
    q_hat[:, state.ROOT_HEIGHT] += np.abs(floating)
    # the scale ambiguity: the estimator's whole scene (body and the ground its feet were put against) sits
    # along the camera rays at d / s**gain, so the root moves by that and the legs keep their pose
    q_hat[:, state.ROOT_POS] += scale_displacement(q[:, state.ROOT_POS], cam_pos, bone_scale,
                                                   cfg["depth_scale_gain"])
    meta = {"camera_position": cam_pos.tolist(), "camera_axis": axis.tolist()}
    if cfg["dropout_rate"] > 0:
        valid = dropout_mask(rng, t, fps, cfg["dropout_rate"], cfg["dropout_burst"])
        q_hat = q_hat[held_source(valid)]
        meta["valid"] = valid
    return q_hat, meta
