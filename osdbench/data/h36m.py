"""Human3.6M (h36m-fetch processing) + TRACE outputs (dataset ``h36m``), the paper's protocol.

Expected files (``dataset.root``):

* ``processed/<S>/<Action>-<subaction>/annot.h5`` as written by h36m-fetch (e.g. ``S9/Walking-1``):
  ``pose/3d-univ`` (and newer versions ``pose/3d``) (N, 32, 3) **camera** coordinates in mm,
  ``camera`` (N,), ``frame`` (N,) 1-based video frames, ``subject``, ``action``, ``subaction``,
  ``intrinsics/<camera>``; rows are one block per camera in the order 54138969, 55011271, 58860488,
  60457274. ``dataset.pose_field`` picks the pose (the authors use ``pose/3d-univ``).
* cameras: the release's ``metadata.xml`` (``<w0>``: per subject x camera the angles and the camera
  centre; it also names each sequence's video) or the authors' ``camera_h36m.npy`` (7 x 4 x 15).
* TRACE results, found by ``dataset.trace_patterns``: the authors' layout
  ``TRACE_results/<S>/<Action>-<sub>/<camera>.npz`` or TRACE's own ``<video>.npz`` (``Walking
  1.60457274.mp4.npz``, needs ``metadata.xml`` for the video name).

World = Rᵀ x_c + C (``conventions.Camera``); the 50 Hz rows are decimated to 25 Hz keeping the odd
0-based frames, as the authors. Protocol (authors' ``data_gen.py``): train S1, S5-S8, test S9, S11;
10 actions x subactions 1-2 (the ablation subset: subaction 1); test camera 60457274 only, training
on all four cameras (``train_cameras``; the authors' ablation setting trains on 60457274 only).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from . import conventions as cv
from .real import Entry, RawRecording, check_units, register, require_dir, split_of
from .schema import DataError
from .trace import find_trace, trace_observation

CAMERAS = ("54138969", "55011271", "58860488", "60457274")
W0_SUBJECTS = 11                                 # metadata.xml lists S1 ... S11
NPY_SUBJECTS = ("S1", "S5", "S6", "S7", "S8", "S9", "S11")  # the authors' camera_h36m.npy
#: folder-name spellings of the same action (the authors write WalkingTogether, the release WalkTogether)
ACTION_ALIASES = {"WalkingTogether": "WalkTogether", "WalkTogether": "WalkingTogether"}


class H36MCameras:
    """Per subject x camera extrinsics from ``metadata.xml`` or ``camera_h36m.npy``; video names from the
    former's ``<mapping>`` when present."""

    def __init__(self, metadata: Path, camera_npy: Path):
        self.extrinsics: dict[tuple[str, str], cv.Camera] = {}
        self.video_prefix: dict[tuple[str, int, int], str] = {}
        if metadata.exists():
            self.source = metadata
            self._read_metadata(metadata)
        elif camera_npy.exists():
            self.source = camera_npy
            self._read_npy(camera_npy)
        else:
            raise DataError(f"{metadata}: file not found (nor {camera_npy}); copy Human3.6M's metadata.xml (from the "
                            "release's visualisation code, also shipped with h36m-fetch) into dataset.root")

    def _read_metadata(self, path: Path) -> None:
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as e:
            raise DataError(f"{path}: not readable XML ({e})") from None
        w0 = root.find("w0")
        if w0 is None or not w0.text:
            raise DataError(f"{path}: field 'w0': missing (the camera parameters of Human3.6M's metadata.xml)")
        try:
            vals = np.array([float(t) for t in w0.text.strip().strip("[]").split()])
        except ValueError:
            raise DataError(f"{path}: field 'w0': not a list of numbers") from None
        need = len(CAMERAS) * W0_SUBJECTS * 6
        if vals.size < need:
            raise DataError(f"{path}: field 'w0': {vals.size} values, expected at least {need}")
        for c, cam in enumerate(CAMERAS):
            for s in range(W0_SUBJECTS):
                ext = vals[(c * W0_SUBJECTS + s) * 6:(c * W0_SUBJECTS + s) * 6 + 6]
                self.extrinsics[(f"S{s + 1}", cam)] = cv.Camera(cv.h36m_rotation(ext[:3]), ext[3:] / 1000.0)
        mapping = root.find("mapping")
        if mapping is not None:
            rows = [[td.text for td in tr] for tr in mapping]
            subjects = rows[0][2:] if rows else []
            for r in rows[1:]:
                try:
                    act, sub = int(r[0]), int(r[1])
                except (TypeError, ValueError):
                    continue
                for subj, prefix in zip(subjects, r[2:]):
                    if prefix:
                        self.video_prefix[(subj, act, sub)] = prefix
        names = root.find("actionnames")
        self.action_ids = {el.text: i + 1 for i, el in enumerate(names)} if names is not None else {}

    def _read_npy(self, path: Path) -> None:
        arr = np.load(path)
        if arr.shape[:2] != (len(NPY_SUBJECTS), len(CAMERAS)) or arr.shape[2] < 6:
            raise DataError(f"{path}: expected shape (7, 4, 15) (subjects S1, S5-S9, S11 x cameras x [angles, "
                            f"t = -R C (mm), intrinsics]), got {arr.shape}")
        for s, subj in enumerate(NPY_SUBJECTS):
            for c, cam in enumerate(CAMERAS):
                self.extrinsics[(subj, cam)] = cv.Camera.from_opencv(cv.h36m_rotation(arr[s, c, :3]),
                                                                     arr[s, c, 3:6] / 1000.0)
        self.action_ids = {}

    def camera(self, subject: str, cam: str) -> cv.Camera:
        if (subject, cam) not in self.extrinsics:
            raise DataError(f"{self.source}: no extrinsics for subject {subject}, camera {cam}")
        return self.extrinsics[(subject, cam)]

    def video(self, subject: str, action: str, sub: int, cam: str) -> str | None:
        act = self.action_ids.get(action) or self.action_ids.get(ACTION_ALIASES.get(action, ""))
        prefix = self.video_prefix.get((subject, act, sub)) if act else None
        return f"{prefix}.{cam}.mp4" if prefix else None


def _annot_dir(proc: Path, subject: str, action: str, sub: int) -> Path:
    d = proc / subject / f"{action}-{sub}"
    alias = ACTION_ALIASES.get(action)
    if not d.exists() and alias and (proc / subject / f"{alias}-{sub}").exists():
        return proc / subject / f"{alias}-{sub}"
    return d


def _read_annot(annot: Path, field: str, cam: str) -> tuple[np.ndarray, np.ndarray]:
    """(pose (N, 32, 3) camera frame in metres, 0-based video frames (N,)) of one camera's rows."""
    import h5py

    if not annot.exists():
        raise DataError(f"{annot}: file not found; process Human3.6M with h36m-fetch (processed/<S>/<Action>-<sub>/)")
    try:
        f = h5py.File(annot, "r")
    except OSError as e:
        raise DataError(f"{annot}: not a readable HDF5 file ({e})") from None
    with f:
        for fld in (field, "camera", "frame"):
            if fld not in f:
                raise DataError(f"{annot}: field '{fld}': missing (expected h36m-fetch's annot.h5 with "
                                f"{field}, camera, frame)")
        pose = np.asarray(f[field], dtype=np.float64)
        camera = np.asarray(f["camera"]).astype(np.int64)
        frame = np.asarray(f["frame"]).astype(np.int64)
    if pose.ndim != 3 or pose.shape[1:] != (32, 3):
        raise DataError(f"{annot}: field '{field}': expected shape (N, 32, 3), got {pose.shape}")
    if not (len(camera) == len(frame) == len(pose)):
        raise DataError(f"{annot}: fields '{field}', 'camera', 'frame' have different lengths")
    rows = camera == int(cam)
    if not rows.any():
        raise DataError(f"{annot}: field 'camera': no rows of camera {cam} (cameras: {sorted(set(camera.tolist()))})")
    if (frame[rows] < 1).any():
        raise DataError(f"{annot}: field 'frame': expected 1-based video frame numbers")
    check_units(annot, field, pose[rows], "mm")
    return pose[rows] / 1000.0, frame[rows] - 1


def entries(cfg) -> list[Entry]:
    d = cfg.dataset
    root = require_dir(Path(d.root), "Human3.6M root", "download Human3.6M (vision.imar.ro/human3.6m), process it "
                       "with h36m-fetch and set dataset.root (or OSDBENCH_H36M_ROOT) to the folder holding "
                       "processed/ and metadata.xml")
    proc = require_dir(root / "processed", "processed/ folder", "run h36m-fetch's process_all.py in dataset.root")
    cams = H36MCameras(Path(d.metadata), Path(d.camera_npy))
    out = []
    for subject in [str(s) for s in list(d.train_subjects) + list(d.test_subjects)]:
        split = split_of(subject, cfg)
        cam_list = d.test_cameras if split == "test" else d.train_cameras
        for action in d.actions:
            for sub in d.subactions:
                for cam in [str(c) for c in cam_list]:
                    adir = _annot_dir(proc, subject, str(action), int(sub))
                    name = f"{subject}_{action}-{sub}_{cam}"
                    meta = {"name": name, "subject": subject, "action": str(action), "subaction": int(sub),
                            "camera": cam, "source": "h36m", "split": split}

                    def read(adir=adir, subject=subject, action=str(action), sub=int(sub), cam=cam, meta=meta):
                        pose_c, frames = _read_annot(adir / "annot.h5", str(d.pose_field), cam)
                        camera = cams.camera(subject, cam)
                        trace = find_trace(d.trace_patterns, root=root, trace_root=d.trace_root, subject=subject,
                                           action=action, subaction=sub, camera=cam,
                                           video=cams.video(subject, action, sub, cam))
                        q_hat, tr = trace_observation(trace, int(frames.max()) + 1, camera, d)
                        return RawRecording(camera.to_world(pose_c), cv.H36M32, q_hat[frames], tr.valid[frames],
                                            frames, float(d.source_fps), adir / "annot.h5",
                                            dict(meta, trace_file=str(trace), trace_track=tr.track_id))

                    out.append(Entry(name, split, meta, read))
    return out


h36m = register("h36m", entries)
