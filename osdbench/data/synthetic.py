"""The embedded synthetic benchmark: procedural, physically sensible motions of the proxy character.

Each clip is built from a pelvis trajectory, world foot targets (planted during stance, swinging arcs
otherwise) and upper-body angle curves; the legs are solved by analytic two-link IK with flat feet, so a
planted foot is exactly on the ground (z = 0) and does not slide. Six motion families: ``walk`` (with
turns), ``squat``, ``lunge``, ``jump``, ``arms`` (arm exercises), ``stand`` (weight shifts). Contacts are
known by construction (the generator's stance schedule); ``osdbench data show`` also reports their
agreement with the paper's label rule.

Everything is deterministic from the seed (numpy ``default_rng``). Generated at 50 Hz (like Human3.6M)
and resampled to the dataset rate by the windowing step.
"""

from __future__ import annotations

import numpy as np
import torch

from osdbench.core import state
from osdbench.core.skeleton import JOINT_NAMES, Skeleton
from osdbench.simulators.kinematics import forward_kinematics

from .schema import Sequence

GENERATION_FPS = 50.0
FAMILIES = ("walk", "squat", "lunge", "jump", "arms", "stand")
J = {n: i for i, n in enumerate(JOINT_NAMES)}
G = 9.81


# ---------------------------------------------------------------------------------------------
# small numpy rotation helpers (generation only; the model uses osdbench.core.state in torch)
# ---------------------------------------------------------------------------------------------
def _rx(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], -1).reshape(*np.shape(a), 3, 3)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(*np.shape(a), 3, 3)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(*np.shape(a), 3, 3)


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def _forward(yaw):
    """Unit forward direction (T, 3) for heading yaw (rotation about z; yaw 0 faces +y)."""
    return np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], -1)


def _right(yaw):
    return np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)


class _Clip:
    """Mutable container the family builders fill in; ``finish`` solves the legs and returns q."""

    def __init__(self, t: np.ndarray, skeleton: Skeleton):
        n = len(t)
        self.t = t
        self.sk = skeleton
        b = skeleton.bone_lengths
        self.l1, self.l2 = b["thigh"], b["shank"]
        self.hip_w = b["hip_width"]
        self.leg = self.l1 + self.l2
        self.pelvis = np.zeros((n, 3))
        self.yaw = np.zeros(n)
        self.pitch = np.zeros(n)  # + bends the pelvis backwards (rotation about the right axis)
        self.roll = np.zeros(n)
        self.ankle = np.zeros((2, n, 3))  # world ankle targets, left/right
        self.foot_yaw = np.zeros((2, n))
        self.contact = np.ones((2, n))
        self.angles = np.zeros((n, 20, 3))  # upper-body angles; legs are overwritten by IK

    # upper-body defaults: arms hanging, elbows slightly flexed
    def relaxed_arms(self, raise_=1.35, elbow=0.25):
        for side, sgn in (("l", -1.0), ("r", 1.0)):
            self.angles[:, J[f"{side}_shoulder"], 2] = sgn * raise_
            self.angles[:, J[f"{side}_elbow"], 0] = sgn * elbow

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.t)
        root_rot = _rz(self.yaw) @ _rx(self.pitch) @ _ry(self.roll)  # (n, 3, 3)
        for f, (side, sgn) in enumerate((("l", -1.0), ("r", 1.0))):
            hip = self.pelvis + np.einsum("nij,j->ni", root_rot, np.array([sgn * self.hip_w, 0, 0]))
            d = np.einsum("nji,nj->ni", root_rot, self.ankle[f] - hip)  # in the pelvis frame
            dist = np.linalg.norm(d, axis=-1)
            reach = 0.999 * self.leg
            d = d * (np.minimum(dist, reach) / np.maximum(dist, 1e-9))[:, None]
            length = np.minimum(dist, reach)
            cos_k = (length**2 - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
            knee = -np.arccos(np.clip(cos_k, -1.0, 1.0))
            v0y = self.l2 * np.sin(knee)
            v0z = -(self.l1 + self.l2 * np.cos(knee))
            c = np.arcsin(np.clip(d[:, 0] / v0z, -1.0, 1.0))
            b = np.arctan2(d[:, 2], d[:, 1]) - np.arctan2(v0z * np.cos(c), v0y)
            b = (b + np.pi) % (2 * np.pi) - np.pi
            r_hip = _rx(b) @ _ry(c)
            r_shank = root_rot @ r_hip @ _rx(knee)
            r_ankle = np.swapaxes(r_shank, -1, -2) @ _rz(self.foot_yaw[f])
            ankle = state.matrix_to_euler_zxy(torch.from_numpy(r_ankle)).numpy()
            base = J[f"{side}_hip"]
            self.angles[:, base] = np.stack([np.zeros(n), b, c], -1)
            self.angles[:, base + 1] = np.stack([np.zeros(n), knee, np.zeros(n)], -1)
            self.angles[:, base + 2] = ankle
            self.angles[:, base + 3] = 0.0
        quat = state.matrix_to_quat(torch.from_numpy(root_rot)).numpy()
        q = state.compose_q(torch.from_numpy(self.pelvis), torch.from_numpy(quat),
                            torch.from_numpy(self.angles)).numpy()
        return q, self.contact.T.copy()


# ---------------------------------------------------------------------------------------------
# families
# ---------------------------------------------------------------------------------------------
def _gait_plants(c: _Clip, t, pelvis_xy_fn, yaw_fn, period, duty, foot, phase0):
    """Stance intervals of one foot -> ankle target (n, 3), foot yaw (n,), contact (n,)."""
    n = len(t)
    offset = phase0 * period
    k0 = int(np.floor((t[0] - offset) / period)) - 1
    k1 = int(np.ceil((t[-1] - offset) / period)) + 1
    starts = np.array([offset + k * period for k in range(k0, k1 + 1)])
    ends = starts + duty * period
    mids = 0.5 * (starts + ends)
    sgn = -1.0 if foot == 0 else 1.0
    plant_xy = pelvis_xy_fn(mids) + sgn * c.hip_w * 0.9 * _right(yaw_fn(mids))[:, :2]
    plant_yaw = yaw_fn(mids)
    ankle = np.zeros((n, 3))
    fyaw = np.zeros(n)
    contact = np.zeros(n)
    for i in range(len(starts) - 1):
        st = (t >= starts[i]) & (t < ends[i])
        ankle[st, :2] = plant_xy[i]
        fyaw[st] = plant_yaw[i]
        contact[st] = 1.0
        sw = (t >= ends[i]) & (t < starts[i + 1])
        if sw.any():
            u = (t[sw] - ends[i]) / (starts[i + 1] - ends[i])
            s = _smoothstep(u)[:, None]
            ankle[sw, :2] = (1 - s) * plant_xy[i] + s * plant_xy[i + 1]
            ankle[sw, 2] = 0.09 * np.sin(np.pi * u) ** 0.7 + 0.012
            fyaw[sw] = (1 - s[:, 0]) * plant_yaw[i] + s[:, 0] * plant_yaw[i + 1]
    return ankle, fyaw, contact


def _walk(c: _Clip, rng, scale):
    t = c.t
    dt = t[1] - t[0]
    v = rng.uniform(0.7, 1.3) * scale
    stride = rng.uniform(0.8, 1.05) * scale
    period = stride / v
    ramp = _smoothstep(t / rng.uniform(0.6, 1.2))
    speed = v * ramp
    turn_amp = rng.uniform(0.0, 0.6)
    turn_T = rng.uniform(3.0, 8.0)
    yaw = rng.uniform(-np.pi, np.pi) + turn_amp * turn_T / (2 * np.pi) * (
        1 - np.cos(2 * np.pi * t / turn_T + rng.uniform(0, 2 * np.pi)))
    xy = np.cumsum(speed[:, None] * _forward(yaw)[:, :2], 0) * dt
    xy -= xy[0]

    def pelvis_xy(tt):
        return np.stack([np.interp(tt, t, xy[:, 0]), np.interp(tt, t, xy[:, 1])], -1)

    def yaw_fn(tt):
        return np.interp(tt, t, yaw)

    c.yaw = yaw
    h0 = 0.905 * c.leg
    c.pelvis[:, :2] = xy
    c.pelvis[:, 2] = h0 - 0.015 * ramp * (1 + np.cos(4 * np.pi * t / period))
    c.pitch = -0.06 * ramp
    c.roll = 0.03 * ramp * np.sin(2 * np.pi * t / period)
    for f in (0, 1):
        c.ankle[f], c.foot_yaw[f], c.contact[f] = _gait_plants(
            c, t, pelvis_xy, yaw_fn, period, 0.62, f, 0.0 if f == 0 else 0.5)
    # before the walk starts (speed ~ 0) both feet stand
    c.relaxed_arms()
    swing = 0.35 * ramp * np.sin(2 * np.pi * t / period)
    c.angles[:, J["l_shoulder"], 1] = swing
    c.angles[:, J["r_shoulder"], 1] = -swing
    c.angles[:, J["thorax"], 0] = 0.08 * np.sin(2 * np.pi * t / period) * ramp
    c.angles[:, J["neck"], 0] = 0.3 * np.sin(2 * np.pi * t / rng.uniform(2, 5))


def _planted(c: _Clip, yaw0, width=1.0, xy0=(0.0, 0.0)):
    for f, sgn in ((0, -1.0), (1, 1.0)):
        c.ankle[f, :, :2] = np.asarray(xy0) + sgn * c.hip_w * width * _right(np.array([yaw0]))[0, :2]
        c.ankle[f, :, 2] = 0.0
        c.foot_yaw[f] = yaw0
        c.contact[f] = 1.0
    c.yaw[:] = yaw0


def _squat(c: _Clip, rng, scale):
    t = c.t
    yaw0 = rng.uniform(-np.pi, np.pi)
    _planted(c, yaw0, width=rng.uniform(1.0, 1.4))
    period = rng.uniform(2.0, 4.0)
    depth = rng.uniform(0.15, 0.38) * scale
    s = 0.5 * (1 - np.cos(2 * np.pi * t / period))
    h0 = 0.93 * c.leg
    c.pelvis[:, 2] = h0 - depth * s
    c.pelvis[:, :2] = -0.35 * depth * s[:, None] * _forward(np.full_like(t, yaw0))[:, :2]
    c.pitch = -0.9 * depth / scale * s
    c.relaxed_arms()
    c.angles[:, J["l_shoulder"], 1] = 1.4 * s * rng.uniform(0.5, 1.0)
    c.angles[:, J["r_shoulder"], 1] = c.angles[:, J["l_shoulder"], 1]
    c.angles[:, J["spine"], 1] = -0.4 * depth / scale * s
    c.angles[:, J["neck"], 1] = 0.4 * depth / scale * s


def _lunge(c: _Clip, rng, scale):
    t = c.t
    yaw0 = rng.uniform(-np.pi, np.pi)
    _planted(c, yaw0)
    period = rng.uniform(2.5, 4.0)
    step = rng.uniform(0.3, 0.45) * scale
    depth = rng.uniform(0.08, 0.14) * scale
    fwd = _forward(np.full_like(t, yaw0))
    h0 = 0.93 * c.leg
    cyc = t / period
    k = np.floor(cyc).astype(int)
    u = cyc - k
    front = k % 2  # which foot steps forward in this cycle
    out = _smoothstep(u / 0.2) - _smoothstep((u - 0.7) / 0.2)  # 0 -> 1 (stepped) -> 0
    down = _smoothstep((u - 0.2) / 0.25) - _smoothstep((u - 0.45) / 0.25)
    for f in (0, 1):
        moving = front == f
        c.ankle[f, :, :2] += (moving * out * step)[:, None] * fwd[:, :2]
        airborne = moving & (((u > 0.0) & (u < 0.2)) | ((u > 0.7) & (u < 0.9)))
        lift = np.where(airborne, 0.07 * np.sin(np.pi * np.where(u < 0.5, u / 0.2, (u - 0.7) / 0.2)), 0.0)
        c.ankle[f, :, 2] = np.where(airborne, lift + 0.012, 0.0)
        c.contact[f] = (~airborne).astype(float)
    c.pelvis[:, :2] = (0.5 * out * step)[:, None] * fwd[:, :2]
    c.pelvis[:, 2] = h0 - depth * down - 0.02 * out
    c.pitch = -0.1 * down
    c.relaxed_arms(raise_=rng.uniform(1.2, 1.45))
    c.angles[:, J["thorax"], 1] = 0.1 * down


def _jump(c: _Clip, rng, scale):
    t = c.t
    n = len(t)
    yaw0 = rng.uniform(-np.pi, np.pi)
    fwd = _forward(np.array([yaw0]))[0]
    period = rng.uniform(1.6, 2.6)
    flight = rng.uniform(0.25, 0.42)
    crouch = rng.uniform(0.12, 0.22) * scale
    hop = rng.uniform(0.0, 0.45) * scale  # forward displacement per jump
    h0 = 0.93 * c.leg
    h_take = 0.985 * c.leg  # legs almost straight at take-off / touch-down
    pel_z = np.full(n, h0)
    pel_s = np.zeros(n)  # forward displacement along fwd
    airborne = np.zeros(n, bool)
    t_jump = 0.6
    for i in range(n):
        tt = t[i]
        k = int(tt // period)
        u = tt - k * period
        base_k = k * hop
        t_take = t_jump
        if u < t_take - 0.45:
            z, s = h0, base_k
        elif u < t_take - 0.15:  # countermovement
            w = (u - (t_take - 0.45)) / 0.3
            z, s = h0 - crouch * _smoothstep(w), base_k
        elif u < t_take:  # push off
            w = (u - (t_take - 0.15)) / 0.15
            z, s = h0 - crouch + (h_take - h0 + crouch) * _smoothstep(w), base_k
        elif u < t_take + flight:  # ballistic flight
            w = u - t_take
            vz = G * flight / 2
            z = h_take + vz * w - 0.5 * G * w * w
            s = base_k + hop * w / flight
            airborne[i] = True
        elif u < t_take + flight + 0.3:  # landing absorption
            w = (u - t_take - flight) / 0.3
            z = h_take + (h0 - crouch * 0.7 - h_take) * _smoothstep(w * 2) + crouch * 0.7 * _smoothstep(w * 2 - 1)
            s = base_k + hop
        else:
            z, s = h0, base_k + hop
        pel_z[i], pel_s[i] = z, s
    c.yaw[:] = yaw0
    c.pelvis[:, :2] = pel_s[:, None] * fwd[:2]
    c.pelvis[:, 2] = pel_z
    c.pitch = -0.25 * (h0 - np.minimum(pel_z, h0)) / max(crouch, 1e-6) * 0.6
    side = _right(np.array([yaw0]))[0]
    for f, sgn in ((0, -1.0), (1, 1.0)):
        planted_xy = (np.floor(t / period) * hop + np.where(
            (t % period) >= t_jump + flight, hop, 0.0))[:, None] * fwd[:2] + sgn * c.hip_w * side[:2]
        c.ankle[f, :, :2] = np.where(airborne[:, None], c.pelvis[:, :2] + sgn * c.hip_w * side[:2], planted_xy)
        c.ankle[f, :, 2] = np.where(airborne, np.maximum(pel_z - 0.97 * c.leg, 0.0) + 0.012, 0.0)
        c.foot_yaw[f] = yaw0
        c.contact[f] = (~airborne).astype(float)
    c.relaxed_arms()
    swing = np.clip((h0 - pel_z) / max(crouch, 1e-6), -1.0, 1.0)
    c.angles[:, J["l_shoulder"], 1] = -0.6 * swing + 0.8 * airborne
    c.angles[:, J["r_shoulder"], 1] = c.angles[:, J["l_shoulder"], 1]


def _arms(c: _Clip, rng, scale):
    t = c.t
    _planted(c, rng.uniform(-np.pi, np.pi), width=rng.uniform(1.0, 1.6))
    c.pelvis[:, 2] = 0.93 * c.leg - 0.01 * np.sin(2 * np.pi * t / 3.0)
    c.relaxed_arms()
    period = rng.uniform(1.2, 3.0)
    ph = 2 * np.pi * t / period
    kind = rng.integers(3)
    for side, sgn in (("l", -1.0), ("r", 1.0)):
        if kind == 0:  # lateral raises
            c.angles[:, J[f"{side}_shoulder"], 2] = sgn * (1.35 - 1.2 * 0.5 * (1 - np.cos(ph)))
        elif kind == 1:  # front raises, alternating
            c.angles[:, J[f"{side}_shoulder"], 1] = 1.3 * 0.5 * (1 - np.cos(ph + (np.pi if sgn > 0 else 0)))
        else:  # curls and circles
            c.angles[:, J[f"{side}_elbow"], 0] = sgn * (0.3 + 1.1 * 0.5 * (1 - np.cos(ph)))
            c.angles[:, J[f"{side}_shoulder"], 0] = 0.4 * np.sin(ph)
        c.angles[:, J[f"{side}_collar"], 2] = sgn * 0.1 * np.sin(ph)
    c.angles[:, J["thorax"], 0] = 0.15 * np.sin(2 * np.pi * t / rng.uniform(3, 6))


def _stand(c: _Clip, rng, scale):
    t = c.t
    yaw0 = rng.uniform(-np.pi, np.pi)
    _planted(c, yaw0, width=rng.uniform(1.0, 1.5))
    period = rng.uniform(2.5, 5.0)
    sway = rng.uniform(0.03, 0.07) * scale
    s = np.sin(2 * np.pi * t / period)
    c.pelvis[:, :2] = (sway * s)[:, None] * _right(np.full_like(t, yaw0))[:, :2]
    c.pelvis[:, 2] = 0.935 * c.leg - 0.01 * np.abs(s)
    c.roll = 0.04 * s
    c.relaxed_arms(raise_=rng.uniform(1.25, 1.45))
    c.angles[:, J["neck"], 0] = 0.5 * np.sin(2 * np.pi * t / rng.uniform(3, 7))
    c.angles[:, J["spine"], 2] = -0.05 * s


_BUILDERS = {"walk": _walk, "squat": _squat, "lunge": _lunge, "jump": _jump, "arms": _arms, "stand": _stand}


def generate_clip(family: str, rng: np.random.Generator, bone_scale: float = 1.0,
                  seconds: float = 8.0, fps: float = GENERATION_FPS):
    """One clip of ``family``: (q (T, 67), keypoints (T, 26, 3), contacts (T, 2), skeleton)."""
    if family not in _BUILDERS:
        raise ValueError(f"unknown motion family {family!r}; valid: {', '.join(FAMILIES)}")
    skeleton = Skeleton.scaled(bone_scale)
    t = np.arange(int(round(seconds * fps))) / fps
    clip = _Clip(t, skeleton)
    _BUILDERS[family](clip, rng, bone_scale)
    q, contacts = clip.finish()
    kp = forward_kinematics(torch.from_numpy(q), torch.from_numpy(skeleton.offsets)).numpy()
    return q, kp, contacts, skeleton


def _quantile_scales(n: int, sd: float) -> np.ndarray:
    from scipy.stats import norm

    return 1.0 + sd * norm.ppf((np.arange(n) + 0.5) / n)


def subject_scales(n_subjects: int, sd: float, test_subjects=(), rng: np.random.Generator | None = None) -> np.ndarray:
    """Bone scales (n_subjects,) of adults (stature SD about 4 %), stratified so a handful of subjects still
    spans the spread: the test subjects are 1 + sd z at the normal quantiles z = Phi^-1((j + 1/2) / k) of
    their own number k (2 test subjects: z = -0.67 and +0.67, one shorter and one taller than average,
    never two short ones by chance), the training subjects likewise for theirs, shuffled by ``rng``."""
    test = sorted(t for t in set(test_subjects) if 0 <= t < n_subjects)
    train = [s for s in range(n_subjects) if s not in test]
    scales = np.empty(n_subjects)
    if test:
        scales[test] = _quantile_scales(len(test), sd)
    if train:
        scales[train] = _quantile_scales(len(train), sd)[(rng or np.random.default_rng(0)).permutation(len(train))]
    return scales


def generate_sequences(cfg, observe) -> list[Sequence]:
    """All synthetic sequences for a dataset config (``n_subjects`` x families x ``clips_per_family``).

    ``observe(q, keypoints, rng, skeleton, fps) -> observation (T, 67)`` adds the kinematics-input noise.
    """
    root = np.random.default_rng(int(cfg.seed))
    scales = subject_scales(int(cfg.n_subjects), float(cfg.bone_scale_sd), [int(s) for s in cfg.get(
        "test_subjects", [])], np.random.default_rng(int(cfg.seed) + 1))
    seqs = []
    for subject in range(int(cfg.n_subjects)):
        srng = np.random.default_rng(root.integers(1 << 62))
        scale = float(scales[subject])
        for family in cfg.families:
            for k in range(int(cfg.clips_per_family)):
                crng = np.random.default_rng(srng.integers(1 << 62))
                q, kp, contacts, skeleton = generate_clip(family, crng, scale, float(cfg.clip_seconds))
                obs = observe(q, kp, crng, skeleton, GENERATION_FPS)
                seqs.append(Sequence(q, kp, obs, contacts, GENERATION_FPS, {
                    "name": f"S{subject}_{family}_{k}", "subject": subject, "action": family,
                    "source": "synthetic", "bone_scale": scale}))
    return seqs

