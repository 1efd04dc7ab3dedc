"""Estimator errors in joint space: noisy 3D joints (T, J, 3) from clean ones, for testing a refiner on
estimators it was not trained with.

The benchmark's observation model (:mod:`osdbench.data.observation`) perturbs joint *angles* and the root of
the proxy's state; a row trained on it (even randomised) has only seen that family. These models perturb the
*joint positions* an estimator writes, as ``osdbench refine`` reads them, by other mechanisms, and are used only
to evaluate (``tools/shipped_model_eval.py``, ``docs/models.md``), never to train:

* ``per_frame``: a per-frame 3D estimator (an image at a time, as HMR 2.0 or a lifting network without a
  temporal model): white per-joint error, larger along the camera's depth, and a per-frame depth error of the
  whole body (its distance to the camera guessed anew each frame);
* ``temporal``: a temporal estimator (a sequence model, as WHAM or GVHMR): little jitter, but slowly varying
  per-joint errors and a root depth drift along the camera ray over seconds;
* ``occlusion``: moderate jitter and bursts in which one limb's joints swing away from the truth for a third of
  a second (self-occlusion), the limb on the side turned away from the camera more often than not, and a body
  scale wrong by a few per cent about the camera (the monocular size-distance ambiguity).

Each takes the camera as :func:`osdbench.data.observation.camera_pose` draws it; all lengths in metres.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .observation import camera_pose, smooth_noise

#: name -> model(joints (T, J, 3), rng, fps, camera position (3,), optical axis (3,), limbs) -> (T, J, 3)
JOINT_NOISE: dict[str, Callable] = {}


def _register(name: str):
    def deco(fn):
        JOINT_NOISE[name] = fn
        return fn
    return deco


def _depth_split(rng, shape, axis: np.ndarray, along: float, across: float) -> np.ndarray:
    """(..., 3) white noise of std ``along`` on the optical ``axis`` (3,) and ``across`` perpendicular to it."""
    e = rng.normal(size=shape) * across
    a = rng.normal(size=shape[:-1])[..., None] * along
    return e - (e @ axis)[..., None] * axis + a * axis


@_register("per_frame")
def per_frame(joints, rng, fps, cam_pos, axis, limbs):
    """White per-joint error (20 mm across the ray, 45 mm along it) and a per-frame body depth error (30 mm)."""
    t, j, _ = joints.shape
    out = joints + _depth_split(rng, (t, j, 3), axis, 0.045, 0.020)
    return out + (0.030 * rng.normal(size=t))[:, None, None] * axis


@_register("temporal")
def temporal(joints, rng, fps, cam_pos, axis, limbs):
    """Per-joint errors varying over 0.6 s (30 mm), a root depth drift over 3 s (120 mm) and 4 mm jitter."""
    t, j, _ = joints.shape
    out = joints + 0.030 * smooth_noise(rng, (t, j, 3), 0.6 * fps) / np.sqrt(3.0)
    out = out + (0.120 * smooth_noise(rng, (t,), 3.0 * fps))[:, None, None] * axis
    return out + 0.004 * rng.normal(size=out.shape)


@_register("occlusion")
def occlusion(joints, rng, fps, cam_pos, axis, limbs):
    """12 mm jitter; 0.8 bursts per second of 0.35 s in which a limb's joints (``limbs``: name -> joint
    indices, root to tip) swing up to 150 mm, growing toward the tip; the body scaled about the camera by a
    factor drawn once (std 4 %)."""
    t, j, _ = joints.shape
    scale = 1.0 + 0.04 * rng.normal()
    out = cam_pos + (joints - cam_pos) * scale
    out = out + 0.012 * rng.normal(size=out.shape)
    length = max(2, int(round(0.35 * fps)))
    window = np.hanning(length + 2)[1:-1]
    names = list(limbs)
    for start in sorted(rng.integers(0, max(1, t - 1), size=rng.poisson(0.8 * t / fps))):
        chain = limbs[names[rng.integers(len(names))]]
        end = min(t, start + length)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        for depth, k in enumerate(chain, start=1):
            out[start:end, k] += 0.150 * depth / len(chain) * direction * window[: end - start, None]
    return out


def noisy_joints(joints: np.ndarray, model: str, rng: np.random.Generator, fps: float,
                 limbs: dict[str, list[int]], scale: float = 1.0) -> np.ndarray:
    """(T, J, 3) joints seen through the joint-space model ``model`` (a key of :data:`JOINT_NOISE`; ``clean``
    returns them unchanged), with a camera drawn as the benchmark's (3.5-6 m away, 0.8-1.8 m high); ``scale``
    multiplies the error it adds (the same draw, larger or smaller)."""
    if model == "clean":
        return joints.copy()
    if model not in JOINT_NOISE:
        raise ValueError(f"joint noise model {model!r}: expected one of clean, {', '.join(JOINT_NOISE)}")
    cam_pos, axis = camera_pose(rng, joints[0].mean(0), (3.5, 6.0), (0.8, 1.8))
    noisy = JOINT_NOISE[model](joints, rng, fps, cam_pos, axis, limbs)
    return joints + float(scale) * (noisy - joints)
