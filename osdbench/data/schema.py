"""One sequence schema for every dataset, validated on load.

A :class:`Sequence` holds (T frames)::

    q            (T, 67)     ground-truth state (osdbench.core.state layout), world z up, metres / radians
    keypoints    (T, 26, 3)  ground-truth keypoints, metres, world
    observation  (T, 67)     the kinematics input q-hat (video estimator or the TRACE-like model)
    contacts     (T, 2)      foot contact labels (left, right) in {0, 1}
    fps          float > 0
    meta         dict        subject, action, camera, source, ...; the subject's skeleton as
                             ``bone_log_scale`` (26,) or ``bone_scale`` (:func:`bone_log_scale`)
    valid        (T,)        optional: 1 where the observation exists, 0 where it is missing (the
                             estimator lost the subject; the observation there holds the last valid value
                             and the loop makes no Kalman update). None = every frame valid.

Datasets are stored as one ``.npz`` of concatenated arrays plus ``lengths`` and a JSON ``meta`` list.
Validation never repairs anything: a bad file raises :class:`DataError` naming the file, the field and
what was expected.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from osdbench.core import state
from osdbench.core.skeleton import N_KEYPOINTS

QUAT_TOLERANCE = 1e-3


class DataError(ValueError):
    """A data file does not match the schema; the message names the file, the field and the fix."""


@dataclass
class Sequence:
    q: np.ndarray
    keypoints: np.ndarray
    observation: np.ndarray
    contacts: np.ndarray
    fps: float
    meta: dict = field(default_factory=dict)
    valid: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return int(self.q.shape[0])


def _fail(source: str, fld: str, msg: str) -> None:
    raise DataError(f"{source}: field '{fld}': {msg}")


def _check_array(source: str, fld: str, arr, shape_tail: tuple, n_frames: int | None) -> np.ndarray:
    arr = np.asarray(arr)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        _fail(source, fld, f"expected a numeric array, got dtype {arr.dtype}")
    expect = ("T",) + shape_tail
    if arr.ndim != len(expect) or tuple(arr.shape[1:]) != shape_tail:
        _fail(source, fld, f"expected shape {expect}, got {tuple(arr.shape)}")
    if n_frames is not None and arr.shape[0] != n_frames:
        _fail(source, fld, f"expected {n_frames} frames (as in 'q'), got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        _fail(source, fld, f"non-finite value (NaN or inf) at index {tuple(int(i) for i in bad)}; "
                           "drop or interpolate those frames before loading")
    return arr


def validate_sequence(seq: Sequence, source: str = "<memory>") -> Sequence:
    """Check shapes, finiteness, unit root quaternions, binary contacts and fps; raise DataError if not."""
    q = _check_array(source, "q", seq.q, (state.Q_DIM,), None)
    t = q.shape[0]
    if t < 2:
        _fail(source, "q", f"expected at least 2 frames, got {t}")
    _check_array(source, "keypoints", seq.keypoints, (26, 3), t)
    obs = _check_array(source, "observation", seq.observation, (state.Q_DIM,), t)
    contacts = _check_array(source, "contacts", seq.contacts, (2,), t)
    if not np.isin(contacts, (0, 1)).all():
        _fail(source, "contacts", "expected binary labels 0/1")
    if seq.valid is not None:
        valid = np.asarray(seq.valid)
        if valid.shape != (t,):
            _fail(source, "valid", f"expected shape ({t},), got {valid.shape}")
        if not np.isin(valid, (0, 1)).all():
            _fail(source, "valid", "expected a 0/1 mask of observed frames")
    for fld, arr in (("q", q), ("observation", obs)):
        norm = np.linalg.norm(np.concatenate([arr[:, state.ROOT_QUAT_XYZ], arr[:, state.ROOT_QUAT_W]], 1), axis=1)
        bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_TOLERANCE)
        if bad.size:
            _fail(source, fld, f"root quaternion (entries 3:6 and 66) not unit length at frame {bad[0]} "
                               f"(|q| = {norm[bad[0]]:.4f}); normalise it, real part last (x, y, z, w)")
    try:
        fps = float(seq.fps)
    except (TypeError, ValueError):
        _fail(source, "fps", f"expected a positive number, got {seq.fps!r}")
    if not np.isfinite(fps) or fps <= 0:
        _fail(source, "fps", f"expected a positive number, got {seq.fps!r}")
    return seq


def bone_log_scale(meta: dict) -> np.ndarray:
    """The sequence's own skeleton as per-bone log scales (26,) of the proxy's average bones: the retargeting
    or IK fit's ``bone_log_scale``, else a uniform ``bone_scale`` (the synthetic subjects), else zeros."""
    if "bone_log_scale" in meta:
        return np.asarray(meta["bone_log_scale"], dtype=np.float64)
    return np.full(N_KEYPOINTS, np.log(float(meta.get("bone_scale", 1.0))))


def bone_offsets(meta: dict) -> np.ndarray:
    """(26, 3) bone offsets of the sequence's own skeleton: the proxy's average bones scaled by
    :func:`bone_log_scale`."""
    from osdbench.core.skeleton import Skeleton

    return Skeleton().offsets * np.exp(bone_log_scale(meta))[:, None]


def overall_bone_scale(meta: dict) -> float:
    """The sequence's body size as one number: the summed length of its bones (:func:`bone_offsets`) over the
    proxy's average bones' (1.0 for the average body, s for a uniform ``bone_scale`` s). The observation
    model's ``depth_scale_gain`` reads it (a monocular estimator places a small body too far away)."""
    from osdbench.core.skeleton import bone_length_shares

    return float((bone_length_shares() * np.exp(bone_log_scale(meta))).sum())


# =========================================================================================
# storage
# =========================================================================================
def save_sequences(path: str | Path, sequences: list[Sequence]) -> Path:
    """Write sequences to one compressed ``.npz`` (validated first)."""
    path = Path(path)
    for i, s in enumerate(sequences):
        validate_sequence(s, f"{path} (sequence {i})")
    arrays = dict(
        q=np.concatenate([s.q for s in sequences]).astype(np.float32),
        keypoints=np.concatenate([s.keypoints for s in sequences]).astype(np.float32),
        observation=np.concatenate([s.observation for s in sequences]).astype(np.float32),
        contacts=np.concatenate([s.contacts for s in sequences]).astype(np.uint8),
        valid=np.concatenate([valid_mask(s) for s in sequences]).astype(np.uint8),
        lengths=np.array([s.n_frames for s in sequences], dtype=np.int64),
        fps=np.array([s.fps for s in sequences], dtype=np.float64),
        meta=np.array(json.dumps([s.meta for s in sequences])),
    )
    from osdbench.plumbing.outputs import atomic_write

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: numpy would append .npz to the temporary name
            np.savez_compressed(f, **arrays)

    # atomic and per process: a killed or failing build (full disk) never leaves a half-written cache
    return atomic_write(path, write)


REQUIRED_FIELDS = ("q", "keypoints", "observation", "contacts", "lengths", "fps", "meta")


def held_source(valid: np.ndarray) -> np.ndarray:
    """(T,) index of the frame whose observation each frame shows when missing frames hold the last valid
    one (frames before the first valid one show the first valid one). valid (T,) bool / 0-1."""
    valid = np.asarray(valid) > 0.5
    if not valid.any():
        raise ValueError("no valid frame to hold")
    src = np.maximum.accumulate(np.where(valid, np.arange(len(valid)), -1))
    src[src < 0] = int(np.flatnonzero(valid)[0])
    return src


def valid_mask(seq: Sequence) -> np.ndarray:
    """(T,) float mask of observed frames (all ones when the sequence has none)."""
    return np.ones(seq.n_frames) if seq.valid is None else np.asarray(seq.valid, dtype=np.float64)


def load_sequences(path: str | Path) -> list[Sequence]:
    """Read and validate a dataset ``.npz`` written by :func:`save_sequences`."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: file not found")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 - turn any reader error into one clear message
        raise DataError(f"{path}: not a readable .npz file ({e})") from None
    missing = [f for f in REQUIRED_FIELDS if f not in z.files]
    if missing:
        raise DataError(f"{path}: field '{missing[0]}': missing (expected fields {', '.join(REQUIRED_FIELDS)})")
    arrays = {f: z[f] for f in REQUIRED_FIELDS}  # decompress each field once
    lengths = arrays["lengths"]
    total = int(lengths.sum())
    arrays["valid"] = z["valid"] if "valid" in z.files else np.ones(total, np.uint8)  # older files: all valid
    for fld in ("q", "keypoints", "observation", "contacts", "valid"):
        if arrays[fld].shape[0] != total:
            raise DataError(f"{path}: field '{fld}': expected {total} frames (sum of 'lengths'), "
                            f"got {arrays[fld].shape[0]}")
    try:
        meta = json.loads(str(arrays["meta"]))
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: field 'meta': not valid JSON ({e.msg} at character {e.pos})") from None
    if not isinstance(meta, list) or not all(isinstance(m, dict) for m in meta):
        raise DataError(f"{path}: field 'meta': expected a JSON list of one object per sequence")
    fps = arrays["fps"]
    if len(meta) != len(lengths) or len(fps) != len(lengths):
        raise DataError(f"{path}: field 'meta'/'fps': expected one entry per sequence ({len(lengths)})")
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    seqs = []
    for i in range(len(lengths)):
        sl = slice(bounds[i], bounds[i + 1])
        seq = Sequence(arrays["q"][sl].astype(np.float64), arrays["keypoints"][sl].astype(np.float64),
                       arrays["observation"][sl].astype(np.float64), arrays["contacts"][sl].astype(np.float64),
                       float(fps[i]), meta[i], arrays["valid"][sl].astype(np.float64))
        seqs.append(validate_sequence(seq, f"{path} (sequence {i}, {meta[i].get('name', '')})"))
    return seqs
