"""SportsPose + TRACE outputs (dataset ``sportspose``), the paper's protocol.

Expected files (``dataset.root``; layout of the dataset's own loader, ``sportspose/dataset.py``):

* ``data/<session>/<S>/<activity>/<activity>NNNN.npy``: (T, 17, 3) **COCO-17** joints, metres, world
  with z pointing **down**; ``<activity>NNNN_timing.pkl`` beside it (the recording's clock, below);
* ``data/<session>/<S>/calib.pkl``: ``calibration`` (one dict {f, c, k, R, T, tpr} per camera, OpenCV
  x_c = R x_w + T) and ``numtimesrot90clockwise`` (per camera: the view is shown rotated);
* TRACE results by ``dataset.trace_patterns`` (the authors': ``TRACE_results/indoors/<S>/<recording>/
  CAM3_rotated_video_<N>.avi.npz``, TRACE run on the right view rotated upright).

Conversions: COCO -> our keypoints (root = mean of the hips, head = mean of the ears;
``conventions.py``), z-down -> z-up by (-x, y, -z) as the authors; TRACE's camera is the calibrated
camera rotated by ``numtimesrot90clockwise`` when ``trace_video_rotated`` (the video TRACE saw was upright).
Mocap frame i is video frame i, as in the official loader.

Time: each recording ships its own clock, ``<activity>NNNN_timing.pkl`` (``times_ms`` per camera, the
capture time of each frame; ``video_index`` per camera, the frame counter). With ``dataset.timing:
timestamps`` (default) the recording is resampled to 25 Hz on ``times_ms`` of the configured camera (or
``video_index / source_fps`` without it); ``source_fps`` (90, the official loader's rate) is only the
fallback for a recording without a timing file, and a clock more than 5 % off it is reported. The authors
read SportsPose as 50 Hz and kept the odd frames (``dataset.timing=source_fps dataset.source_fps=50``
reproduces that): on 90 Hz recordings their 25 Hz sequences are 45 Hz motion, 1.8x slow (docs/data.md).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from osdbench.plumbing.safe_files import load_pickle

from . import conventions as cv
from .real import Entry, RawRecording, check_clock, check_units, register, require_dir, split_of
from .schema import DataError
from .trace import find_trace, trace_observation


def _pickle(path: Path) -> dict:
    if not path.exists():
        raise DataError(f"{path}: file not found (SportsPose layout: data/<session>/<S>/calib.pkl and "
                        "data/<session>/<S>/<activity>/<activity>NNNN.npy)")
    try:
        return load_pickle(path)
    except ValueError as e:  # a damaged pickle, or one naming more than arrays and containers
        raise DataError(str(e)) from None


def read_camera(path: Path, index: int, rotated: bool) -> cv.Camera:
    calib = _pickle(path)
    cams = calib.get("calibration") if isinstance(calib, dict) else None
    if cams is None or len(cams) <= index:
        raise DataError(f"{path}: field 'calibration': expected a list with camera {index} (dataset.camera_index)")
    c = cams[index]
    if not isinstance(c, dict) or "R" not in c or "T" not in c:
        raise DataError(f"{path}: field 'calibration[{index}]': expected a dict with R and T")
    camera = cv.Camera.from_opencv(np.asarray(c["R"], np.float64), np.asarray(c["T"], np.float64),
                                   cv.up_rotation("-z"))
    if rotated:
        rot = calib.get("numtimesrot90clockwise")
        if rot is None or len(rot) <= index:
            raise DataError(f"{path}: field 'numtimesrot90clockwise': missing camera {index}; set "
                            "dataset.trace_video_rotated=false if TRACE saw the unrotated video")
        camera = camera.rotated_image(int(rot[index]))
    return camera


def read_joints(path: Path, camera_index: int, d) -> tuple[np.ndarray, np.ndarray | None]:
    """The recording's COCO joints (T, 17, 3) and, with ``dataset.timing: timestamps`` and a timing file,
    each row's time in seconds on the recording's own clock (else None: rows 1/source_fps apart)."""
    if not path.exists():
        raise DataError(f"{path}: file not found (expected (T, 17, 3) COCO joints, metres)")
    pts = np.load(path).astype(np.float64)
    if pts.ndim != 3 or pts.shape[1:] != (17, 3):
        raise DataError(f"{path}: field 'joints': expected shape (T, 17, 3) (COCO-17), got {pts.shape}")
    check_units(path, "joints", pts, "m")
    timing = path.with_name(path.stem + "_timing.pkl")
    if not timing.exists():
        return pts, None
    t = _pickle(timing)
    vi = t.get("video_index") if isinstance(t, dict) else None
    if vi is not None and len(vi) > camera_index and len(vi[camera_index]) < len(pts):
        pts = pts[: len(vi[camera_index])]  # frames the video of this camera does not have
    if str(d.timing) != "timestamps":
        return pts, None
    for fld, scale in (("times_ms", 1e-3), ("video_index", 1.0 / float(d.source_fps))):
        col = t.get(fld) if isinstance(t, dict) else None
        if col is None:
            continue
        if len(col) <= camera_index or len(col[camera_index]) < len(pts):
            raise DataError(f"{timing}: field '{fld}': expected one entry per camera with at least {len(pts)} "
                            f"times for camera {camera_index}; set dataset.timing=source_fps to ignore the file")
        times = np.asarray(col[camera_index], np.float64)[: len(pts)] * scale
        return pts, check_clock(times, float(d.source_fps), timing, f"{fld}[{camera_index}]")
    return pts, None


def entries(cfg) -> list[Entry]:
    d = cfg.dataset
    root = require_dir(Path(d.root), "SportsPose root", "download SportsPose and set dataset.root (or "
                       "OSDBENCH_SPORTSPOSE_ROOT) to the folder holding data/indoors/S02 ...")
    session = root / "data" / str(d.session)
    cam = int(d.camera_index)
    out = []
    for subject in [str(s) for s in list(d.train_subjects) + list(d.test_subjects)]:
        split = split_of(subject, cfg)
        for rec in [str(r) for r in d.recordings]:
            m = re.fullmatch(r"([a-z_]+?)(\d{4})", rec)
            if not m:
                raise DataError(f"dataset.recordings: {rec!r} is not <activity>NNNN (e.g. jump0000)")
            activity, number = m.group(1), int(m.group(2))
            name = f"{subject}_{rec}"
            meta = {"name": name, "subject": subject, "action": activity, "recording": rec, "camera": str(cam),
                    "source": "sportspose", "split": split}

            def read(subject=subject, rec=rec, activity=activity, number=number, meta=meta):
                gt = session / subject / activity / f"{rec}.npy"
                pts, times = read_joints(gt, cam, d)
                camera = read_camera(session / subject / "calib.pkl", cam, bool(d.trace_video_rotated))
                trace = find_trace(d.trace_patterns, root=root, trace_root=d.trace_root, session=d.session,
                                   subject=subject, recording=rec, activity=activity, camera=cam, index=number)
                n = len(pts)
                q_hat, tr = trace_observation(trace, n, camera, d)
                world = pts @ cv.up_rotation("-z").T
                clock = "timestamps" if times is not None else f"{float(d.source_fps):g} Hz"
                return RawRecording(world, cv.COCO17, q_hat, tr.valid, np.arange(n), float(d.source_fps), gt,
                                    dict(meta, trace_file=str(trace), trace_track=tr.track_id, clock=clock), times)

            out.append(Entry(name, split, meta, read))
    return out


sportspose = register("sportspose", entries)
