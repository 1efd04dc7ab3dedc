"""Fit3D + TRACE outputs (dataset ``fit3d``), the paper's protocol.

Expected files (``dataset.root`` = the folder holding the subject folders, Fit3D's ``train/``), as
read by the dataset's own tools (imar_vision_datasets_tools ``util/dataset_util.py``):

* ``<s>/joints3d_25/<action>.json``: ``{"joints3d_25": (T, 25, 3)}`` world coordinates, metres, z up;
* ``<s>/camera_parameters/<camera>/<action>.json``: ``extrinsics`` {R (3, 3), T (1, 3)} with
  x_c = R (x_w - T), plus ``intrinsics_w_distortion`` and ``intrinsics_wo_distortion``;
* ``<s>/videos/<camera>/<action>.mp4`` (50 Hz), which can be longer than the mocap: like the tools
  (``read_video(...)[:seq_len]``) only its first T frames are used, so TRACE detections after the
  mocap's last frame are dropped;
* TRACE results by ``dataset.trace_patterns``: the authors' (``data_gen.py``) ``fit3d/TRACE_results/<s>/
  <camera>/<action>/<action>.mp4.npz``, beside ``train/`` (``trace_root``'s default), then other layouts,
  ``TRACE_results`` inside ``train/`` among them.

Feet: the two foot points per foot of ``joints3d_25`` (their anatomical identity is not documented) give
the measured sole height (the lower of the two) that the ground-truth fit follows (``ik.py``).

Protocol (authors' ``data_gen.py``): camera 60457274, train s03 s04 s05 s07 s08 s10, test s09 s11,
their 41 actions; 50 -> 25 Hz keeping the odd 0-based frames.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import conventions as cv
from .real import Entry, RawRecording, check_units, register, require_dir, split_of
from .schema import DataError
from .trace import find_trace, trace_observation

#: Fit3D's two foot points per foot (joints 19-20 hang from the left ankle, 17-18 from the right, as the
#: dataset tools' limbs draw them), left then right: (2, 2) indices into the 25 joints
FOOT_POINTS = np.array([[cv.FIT3D25_NAMES.index(f"{side}_foot_point_{i}") for i in (1, 2)]
                        for side in ("left", "right")])


def _json(path: Path) -> dict:
    if not path.exists():
        raise DataError(f"{path}: file not found (Fit3D layout: <subject>/joints3d_25/<action>.json and "
                        "<subject>/camera_parameters/<camera>/<action>.json)")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataError(f"{path}: not readable JSON ({e})") from None


def read_camera(path: Path, to_ours: np.ndarray) -> cv.Camera:
    ext = _json(path).get("extrinsics")
    if not isinstance(ext, dict) or "R" not in ext or "T" not in ext:
        raise DataError(f"{path}: field 'extrinsics': expected {{'R': 3x3, 'T': [[x, y, z]]}}")
    try:
        return cv.Camera(np.asarray(ext["R"], np.float64).reshape(3, 3), np.asarray(ext["T"], np.float64).reshape(3),
                         to_ours)
    except ValueError:
        raise DataError(f"{path}: field 'extrinsics': R must be 3x3 and T hold 3 values") from None


def read_joints(path: Path) -> np.ndarray:
    data = _json(path)
    if "joints3d_25" not in data:
        raise DataError(f"{path}: field 'joints3d_25': missing")
    pts = np.asarray(data["joints3d_25"], dtype=np.float64)
    if pts.ndim != 3 or pts.shape[1:] != (25, 3):
        raise DataError(f"{path}: field 'joints3d_25': expected shape (T, 25, 3), got {pts.shape}")
    check_units(path, "joints3d_25", pts, "m")
    return pts


def entries(cfg) -> list[Entry]:
    d = cfg.dataset
    root = require_dir(Path(d.root), "Fit3D root", "download Fit3D (fit3d.imar.ro) and set dataset.root "
                       "(or OSDBENCH_FIT3D_ROOT) to the folder holding the subject folders s03 ... s11")
    to_ours = cv.up_rotation(str(d.up_axis))
    cam = str(d.camera)
    out = []
    for subject in [str(s) for s in list(d.train_subjects) + list(d.test_subjects)]:
        split = split_of(subject, cfg)
        for action in [str(a) for a in d.actions]:
            name = f"{subject}_{action}_{cam}"
            meta = {"name": name, "subject": subject, "action": action, "camera": cam, "source": "fit3d",
                    "split": split}

            def read(subject=subject, action=action, meta=meta):
                gt = root / subject / "joints3d_25" / f"{action}.json"
                pts = read_joints(gt)
                camera = read_camera(root / subject / "camera_parameters" / cam / f"{action}.json", to_ours)
                trace = find_trace(d.trace_patterns, root=root, trace_root=d.trace_root, subject=subject,
                                   action=action, camera=cam)
                n = len(pts)
                q_hat, tr = trace_observation(trace, n, camera, d)
                world = pts @ to_ours.T
                return RawRecording(world, cv.FIT3D25, q_hat, tr.valid, np.arange(n), float(d.source_fps), gt,
                                    dict(meta, trace_file=str(trace), trace_track=tr.track_id,
                                         trace_rows_after_mocap=tr.n_rows_beyond),
                                    sole_height=world[:, FOOT_POINTS, 2].min(-1))

            out.append(Entry(name, split, meta, read))
    return out


fit3d = register("fit3d", entries)
