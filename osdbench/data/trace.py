"""TRACE (ROMP ``trace2``) result files -> per-frame observations q-hat in our world frame.

What TRACE writes (``simple_romp/trace2``: ``TRACE.save_results``), per video ``<video basename>.npz``
(e.g. ``Walking 1.60457274.mp4.npz``) with two entries:

* ``outputs``: a pickled dict of 14 arrays with **one row per detection**, not per frame —
  ``reorganize_idx`` (N,) int64, the 0-based frame of each row; ``track_ids`` (N,) int64, the person
  (ids from 1); ``cam_trans`` (N, 3) the pelvis in camera coordinates (metres; SMPL ``root_align``, so
  no SMPL pelvis offset is added); ``smpl_thetas`` (N, 72) axis-angle, camera frame; ``smpl_betas``
  (N, 10); ``j3d``, ``joints_h36m17``, ``pj2d``, ``pj2d_org``, ``pj2d_org_h36m17``, ``world_cams``,
  ``world_trans``, ``world_global_rots``, ``center_confs``. All float32 but the two indices. Rows come
  per 8-frame clip, one track after another; frames without a detection have no row.
* ``imgpaths``: the frame image paths.

plus ``<video basename>_tracking.npz`` (tracking by image name), which is not needed: rows are placed
in frames by ``reorganize_idx``. Only ``reorganize_idx``, ``track_ids``, ``cam_trans``, ``smpl_thetas``
and (to break ties) ``center_confs`` are read.

The tracked subject is the track with the most detected frames (``trace_track: auto``; ties -> the
lower id) unless a track id is configured. Frames where it has no detection are **missing**: their
``valid`` flag is 0 and the observation holds the last detected value (the first detection before
it), so arrays stay finite; the loop treats them as missing observations (no Kalman update).
A file without ``reorganize_idx`` (rows already one per frame, as the authors' ``data_gen.py``
assumes) is accepted when its row count equals the frame count.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from osdbench.core import state
from osdbench.core.skeleton import JOINT_NAMES
from osdbench.plumbing.safe_files import UnsafeFileError, load_numpy

from .schema import DataError, held_source

log = logging.getLogger("osdbench.data")

#: SMPL body frame (x left, y up, z forward) -> ours (x right, y forward, z up)
SMPL_TO_OURS = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])
#: SMPL joint(s) whose local rotations make each of our 20 joints. ``thorax``: the authors map SMPL
#: spine3 alone (spine2 dropped, ``trace_thorax: authors``); ``compose`` uses spine2 then spine3.
SMPL_FOR_JOINT = {"l_hip": [1], "l_knee": [4], "l_ankle": [7], "l_foot": [10], "r_hip": [2], "r_knee": [5],
                  "r_ankle": [8], "r_foot": [11], "spine": [3], "thorax": [9], "l_collar": [13],
                  "l_shoulder": [16], "l_elbow": [18], "l_wrist": [20], "r_collar": [14], "r_shoulder": [17],
                  "r_elbow": [19], "r_wrist": [21], "neck": [12], "head": [15]}
THORAX_COMPOSED = [6, 9]


@dataclass
class TraceTrack:
    """One person's TRACE output placed on a video's frames (F = number of video frames)."""

    cam_trans: np.ndarray   # (F, 3) pelvis, camera frame, metres (held over missing frames)
    thetas: np.ndarray      # (F, 72) SMPL axis-angle, camera frame
    valid: np.ndarray       # (F,) bool: a detection of this track at this frame
    track_id: int
    n_rows_beyond: int      # detections after the last frame (e.g. a video longer than the mocap), dropped


#: the most video frames a TRACE result may index (its frame indices allocate the placed track)
MAX_VIDEO_FRAMES = 1_000_000


def _outputs(path: Path) -> dict:
    if not path.exists():
        raise DataError(f"{path}: file not found; run TRACE (ROMP trace2) on the sequence's video and keep its "
                        "<video>.npz result there (or set dataset.trace_patterns)")
    try:
        raw = load_numpy(path)["outputs"]
        outputs = raw.item() if raw.dtype == object else None
    except UnsafeFileError as e:
        raise DataError(str(e)) from None
    except Exception as e:  # noqa: BLE001
        raise DataError(f"{path}: field 'outputs': not readable ({e}); expected TRACE's np.savez(path, "
                        "outputs=dict, imgpaths=list)") from None
    if not isinstance(outputs, dict):
        raise DataError(f"{path}: field 'outputs': expected TRACE's dict of arrays (cam_trans, smpl_thetas, "
                        "reorganize_idx, track_ids, ...)")
    return outputs


def _column(path: Path, outputs: dict, key: str, width: int | None, dtype=np.float64) -> np.ndarray:
    if key not in outputs:
        raise DataError(f"{path}: field 'outputs.{key}': missing (keys: {', '.join(sorted(outputs))})")
    arr = np.asarray(outputs[key])
    if width is None:
        if arr.ndim != 1:
            raise DataError(f"{path}: field 'outputs.{key}': expected shape (N,), got {arr.shape}")
    elif arr.ndim != 2 or arr.shape[1] != width:
        raise DataError(f"{path}: field 'outputs.{key}': expected shape (N, {width}), got {arr.shape}")
    arr = arr.astype(dtype)
    if not np.isfinite(arr).all():
        raise DataError(f"{path}: field 'outputs.{key}': non-finite values at rows "
                        f"{np.flatnonzero(~np.isfinite(arr).reshape(len(arr), -1).all(1))[:5].tolist()}")
    return arr


def video_frames(path: Path) -> int:
    """Number of video frames a TRACE file covers (its last ``reorganize_idx`` + 1), for a video without
    ground truth to fix the count."""
    frames = int(_column(path, _outputs(path), "reorganize_idx", None, np.int64).max()) + 1
    if frames > MAX_VIDEO_FRAMES:
        raise DataError(f"{path}: field 'outputs.reorganize_idx': a frame index of {frames - 1}; a video of at most "
                        f"{MAX_VIDEO_FRAMES} frames was expected (over 9 hours at 30 Hz): keep TRACE's own "
                        "outputs, whose indices count the video's frames")
    return frames


def read_trace(path: Path, n_frames: int, track: str | int = "auto") -> TraceTrack:
    """Place one tracked person's TRACE rows on ``n_frames`` video frames (see the module docstring)."""
    path = Path(path)
    out = _outputs(path)
    cam = _column(path, out, "cam_trans", 3)
    thetas = _column(path, out, "smpl_thetas", 72)
    n = len(cam)
    if len(thetas) != n:
        raise DataError(f"{path}: field 'outputs.smpl_thetas': {len(thetas)} rows but cam_trans has {n}")
    if "reorganize_idx" not in out:
        if n != n_frames:
            raise DataError(f"{path}: field 'outputs.reorganize_idx': missing, and {n} rows for {n_frames} "
                            "frames; keep TRACE's own outputs (they place each detection in its frame)")
        return TraceTrack(cam, thetas, np.ones(n, bool), 1, 0)
    frame = _column(path, out, "reorganize_idx", None, np.int64)
    tid = _column(path, out, "track_ids", None, np.int64) if "track_ids" in out else np.ones(n, np.int64)
    conf = np.asarray(out.get("center_confs", np.ones(n)), np.float64).reshape(n, -1)[:, 0]
    if len(frame) != n or len(tid) != n:
        raise DataError(f"{path}: field 'outputs.reorganize_idx/track_ids': expected {n} rows (as cam_trans)")
    if (frame < 0).any():
        raise DataError(f"{path}: field 'outputs.reorganize_idx': negative frame index")
    inside = frame < n_frames
    ids, counts = np.unique(tid[inside], return_counts=True)
    if ids.size == 0:
        raise DataError(f"{path}: no TRACE detection in the {n_frames} frames of the ground truth")
    if track == "auto":
        chosen = int(ids[np.argmax(counts)])  # argmax takes the first (lowest id) of equal counts
    else:
        chosen = int(track)
        if chosen not in ids:
            raise DataError(f"{path}: field 'outputs.track_ids': no track {chosen} (tracks: {ids.tolist()}); "
                            "set dataset.trace_track=auto or one of those")
    rows = np.flatnonzero((tid == chosen) & inside)
    rows = rows[np.lexsort((-conf[rows], frame[rows]))]  # by frame, most confident first
    rows = rows[np.concatenate([[True], np.diff(frame[rows]) > 0])] if rows.size else rows
    if not rows.size:
        raise DataError(f"{path}: field 'outputs.reorganize_idx': track {chosen} has no detection inside the "
                        f"recording's {n_frames} frames; check the TRACE file belongs to this recording")
    valid = np.zeros(n_frames, bool)
    valid[frame[rows]] = True
    src = held_source(valid)  # hold the last detection over missing frames (the first detection before it)
    placed_cam = np.zeros((n_frames, 3))
    placed_th = np.zeros((n_frames, 72))
    placed_cam[frame[rows]] = cam[rows]
    placed_th[frame[rows]] = thetas[rows]
    if len(ids) > 1 or not valid.all():
        log.info("%s: track %d of %s, detected in %d/%d frames (missing frames are marked invalid)", path.name,
                 chosen, ids.tolist(), int(valid.sum()), n_frames)
    return TraceTrack(placed_cam[src], placed_th[src], valid, chosen, int((~inside).sum()))


def smpl_to_q(cam_trans: np.ndarray, thetas: np.ndarray, rot_to_ours: np.ndarray, pelvis_to_ours,
              thorax: str = "authors") -> np.ndarray:
    """TRACE camera-frame SMPL (T, 3) / (T, 72) -> our q (T, 67) in our world.

    rot_to_ours: rotation taking camera-frame directions into our world (3, 3); pelvis_to_ours: a
    function mapping camera-frame points (T, 3) into our world.
    """
    t = len(cam_trans)
    rots = Rotation.from_rotvec(thetas.reshape(t * 24, 3)).as_matrix().reshape(t, 24, 3, 3)
    a = SMPL_TO_OURS
    root_world = rot_to_ours @ rots[:, 0] @ a.T  # our body frame -> SMPL body -> camera -> our world
    pelvis_world = pelvis_to_ours(cam_trans)
    if thorax not in ("authors", "compose"):
        raise ValueError(f"dataset.trace_thorax must be 'authors' or 'compose', got {thorax!r}")
    angles = np.zeros((t, 20, 3))
    for j, name in enumerate(JOINT_NAMES):
        chain = THORAX_COMPOSED if (name == "thorax" and thorax == "compose") else SMPL_FOR_JOINT[name]
        r = rots[:, chain[0]]
        for s in chain[1:]:
            r = r @ rots[:, s]
        angles[:, j] = state.matrix_to_euler_zxy(torch.from_numpy(a @ r @ a.T)).numpy()
    quat = state.matrix_to_quat(torch.from_numpy(root_world))
    return state.compose_q(torch.from_numpy(pelvis_world), quat, torch.from_numpy(angles)).numpy()


def trace_observation(path: Path, n_frames: int, camera, d) -> tuple[np.ndarray, TraceTrack]:
    """A TRACE file seen by ``camera`` (``conventions.Camera``) -> (q-hat (F, 67) in our world, the track);
    ``d`` is the dataset config (``trace_track``, ``trace_thorax``)."""
    tr = read_trace(path, n_frames, d.trace_track)
    q_hat = smpl_to_q(tr.cam_trans, tr.thetas, camera.rotation_to_ours, camera.to_world, str(d.trace_thorax))
    return q_hat, tr


def find_trace(patterns, **fields) -> Path:
    """The first existing file among ``patterns`` (format strings over ``fields``); DataError listing the
    paths tried when none exists."""
    tried = []
    unknown = [k for k, v in fields.items() if v is None]
    for p in patterns:
        if any("{" + k + "}" in str(p) for k in unknown):
            continue  # e.g. {video} without a metadata.xml naming the video
        try:
            path = Path(os.path.normpath(str(p).format(**fields)))
        except (KeyError, IndexError) as e:
            raise DataError(f"dataset.trace_patterns: {p!r} uses an unknown field {e}; fields: "
                            f"{', '.join(sorted(fields))}") from None
        if path.exists():
            return path
        tried.append(str(path))
    if not tried:
        raise DataError(f"dataset.trace_patterns: no pattern can be filled (unknown: {', '.join(unknown)})")
    raise DataError(f"{tried[0]}: file not found (also tried: {'; '.join(tried[1:]) or 'nothing else'}); run "
                    "TRACE on the video and keep its <video>.npz there, or set dataset.trace_patterns")
