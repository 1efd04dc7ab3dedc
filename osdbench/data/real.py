"""What the real-protocol loaders share: recordings, decimation, the ground-truth fit, ``data check``.

A loader (``h36m.py``, ``fit3d.py``, ``sportspose.py``) lists the recordings its protocol expects
(:class:`Entry`, one per subject x action x camera) and reads one into a :class:`RawRecording`: the
dataset's joints already in our world frame (metres, z up; ``conventions.py``), the TRACE observation
(``trace.py``) on the same frames with its ``valid`` mask, and each row's 0-based video frame.
:func:`assemble` turns that into a :class:`~osdbench.data.schema.Sequence`:

1. **decimation** to ``dataset.fps`` keeping the frames the authors keep (``decimation_offset``: their
   ``data_gen.py`` keeps the odd 0-based frames of the 50 Hz recordings); a file that is already
   subsampled keeps its frames when its step is the decimation step, and is refused when it is coarser
   than ``dataset.fps`` (stock h36m-fetch keeps every 5th or 64th frame);
2. the ground-truth q fitted to the measured keypoints by the batched IK of ``cmu.py`` (measured
   keypoints keep their measured positions; the others come from the fit);
3. contact labels by the paper's rule on the 25 Hz keypoints.

Alignment (whole recording at its first frame, then windows) is ``dataset.align: recording`` in
``windows.py``, as for every dataset.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .contacts import contact_labels
from .conventions import JointMap
from .schema import DataError, Sequence

log = logging.getLogger("osdbench.data")


@dataclass
class RawRecording:
    joints: np.ndarray       # (T, J, 3) dataset joints in our world, metres, z up
    joint_map: JointMap
    observation: np.ndarray  # (T, 67) TRACE q-hat in our world
    valid: np.ndarray        # (T,) bool: TRACE detected the subject at this frame
    frames: np.ndarray       # (T,) 0-based video frame of each row
    video_fps: float         # frame rate of the video / mocap before any subsampling
    source: Path             # the ground-truth file (named in errors)
    meta: dict = field(default_factory=dict)


@dataclass
class Entry:
    """One recording the protocol expects; ``read`` raises DataError naming the file when it is missing
    or malformed."""

    name: str
    split: str
    meta: dict
    read: Callable[[], RawRecording]


# =========================================================================================
# shared helpers for the loaders
# =========================================================================================
def require_dir(path: Path, what: str, fix: str) -> Path:
    if not path.is_dir():
        raise DataError(f"{path}: {what} not found; {fix}")
    return path


def split_of(subject: str, cfg) -> str | None:
    if subject in [str(s) for s in cfg.dataset.test_subjects]:
        return "test"
    if subject in [str(s) for s in cfg.dataset.train_subjects]:
        return "train"
    return None


def check_units(path: Path, fld: str, joints: np.ndarray, unit: str) -> None:
    """Refuse joints whose magnitudes do not look like ``unit`` (mm or m): a person is 1-2 m tall."""
    extent = float(np.median(np.ptp(joints, axis=-2).max(-1)))  # per-frame body extent
    if unit == "mm" and extent < 20:
        raise DataError(f"{path}: field '{fld}': body extent {extent:.2f} looks like metres; expected millimetres "
                        "(h36m-fetch writes mm)")
    if unit == "m" and extent > 20:
        raise DataError(f"{path}: field '{fld}': body extent {extent:.0f} looks like millimetres; expected metres")


def decimation(frames: np.ndarray, video_fps: float, fps: float, offset: int, source: Path) -> tuple[np.ndarray, float]:
    """Rows to keep to reach ``fps`` from rows at 0-based video ``frames``; returns (row mask, rate of the kept
    rows). Exact decimation keeps frames with ``frame % k == offset`` (k = video_fps / fps)."""
    if len(frames) < 2:
        raise DataError(f"{source}: field 'frame': {len(frames)} frame(s); expected a recording")
    step = np.diff(frames)
    if (step <= 0).any():
        raise DataError(f"{source}: field 'frame': frame indices not increasing (at row {int(np.argmax(step <= 0))})")
    if (step != step[0]).any():
        raise DataError(f"{source}: field 'frame': irregular frame steps {sorted(set(step.tolist()))[:5]} "
                        "(h36m-fetch's motion-based frame selection); re-run the processing keeping every frame")
    step = int(step[0])
    rate = video_fps / step
    if rate < fps - 1e-9:
        raise DataError(f"{source}: field 'frame': every {step}th frame ({rate:.2f} Hz) is coarser than "
                        f"dataset.fps={fps:g}; re-run the processing keeping every frame (h36m-fetch: "
                        "select_frame_indices_to_include returning all frames, as the authors did)")
    ratio = video_fps / fps
    k = int(round(ratio))
    if abs(ratio - k) > 1e-6:  # not an integer decimation: windows.resample interpolates
        return np.ones(len(frames), bool), rate
    if step == k:
        if frames[0] % k != offset % k:
            log.warning("%s: the file keeps frames %d, %d, ... (0-based); the authors keep those with frame %% %d "
                        "== %d", source, frames[0], frames[1], k, offset % k)
        return np.ones(len(frames), bool), rate
    if k % step:
        return np.ones(len(frames), bool), rate
    return frames % k == offset % k, fps


def ground_truth(points: np.ndarray, joint_map: JointMap, iters: int) -> tuple[np.ndarray, np.ndarray]:
    """Measured keypoints (T, K, 3) in ``joint_map.ids`` order -> (q (T, 67) fitted by IK, keypoints (T, 26, 3))."""
    from .cmu import fit_clip

    q, kp, _, _ = fit_clip(points, joint_map.ids, iters=iters)
    kp[:, joint_map.ids] = points
    return q, kp


def assemble(raw: RawRecording, cfg) -> Sequence:
    d = cfg.dataset
    keep, rate = decimation(raw.frames, raw.video_fps, float(d.fps), int(d.decimation_offset), raw.source)
    if keep.sum() < 2:
        raise DataError(f"{raw.source}: field 'frame': fewer than 2 frames left after decimation to {d.fps:g} Hz")
    points = raw.joint_map(raw.joints[keep])
    q, kp = ground_truth(points, raw.joint_map, int(d.ik_iters))
    valid = raw.valid[keep]
    meta = dict(raw.meta, trace_valid_fraction=round(float(valid.mean()), 4))
    return Sequence(q, kp, raw.observation[keep], contact_labels(kp), rate, meta, valid.astype(np.float64))


def load_entries(entries: list[Entry], cfg, dataset: str) -> list[Sequence]:
    """Read and assemble every entry; a missing or bad recording is an error unless
    ``dataset.allow_missing`` (then it is skipped with a warning)."""
    from tqdm import tqdm

    seqs, skipped = [], []
    for e in tqdm(entries, desc=f"{dataset}: fitting recordings", unit="rec", leave=False):
        try:
            seqs.append(assemble(e.read(), cfg))
        except DataError as err:
            if not bool(cfg.dataset.allow_missing):
                raise DataError(f"{err} [run `osdbench data check dataset={dataset}` to see every problem; "
                                "dataset.allow_missing=true skips such recordings]") from None
            skipped.append(e.name)
            log.warning("skipped %s: %s", e.name, err)
    if skipped:
        log.warning("%s: %d of %d recordings skipped (dataset.allow_missing=true)", dataset, len(skipped),
                    len(entries))
    if not seqs:
        raise DataError(f"{dataset}: no recording could be loaded (run `osdbench data check dataset={dataset}`)")
    return seqs


def register(name: str, entries_of: Callable[[object], list[Entry]]):
    """Register a real dataset source ``name`` built from its protocol's entries (cached, checkable)."""
    from osdbench.plumbing.registry import DATASETS

    def build(cfg) -> list[Sequence]:
        return load_entries(entries_of(cfg), cfg, name)

    build.cacheable = True
    build.entries = entries_of
    build.__doc__ = f"The {name} dataset (see osdbench/data/{name}.py)."
    return DATASETS.register(name)(build)


def check(entries: list[Entry]) -> tuple[list[dict], list[str]]:
    """Read every expected recording without fitting it: (rows for a table, problems with their fixes)."""
    rows, problems = [], []
    for e in entries:
        row = {"recording": e.name, "split": e.split}
        try:
            raw = e.read()
        except DataError as err:
            row["status"] = "missing" if "not found" in str(err) else "bad"
            problems.append(str(err))
        else:
            step = np.diff(raw.frames)
            row.update(frames=len(raw.frames), frame_step=int(step[0]) if len(step) else 0,
                       trace_detected=f"{100 * raw.valid.mean():.1f}%", status="ok")
            if raw.valid.mean() < 0.5:
                row["status"] = "sparse"
                problems.append(f"{e.name}: TRACE detected the subject in only {100 * raw.valid.mean():.0f}% of "
                                "the frames; check the tracked person (dataset.trace_track)")
        rows.append(row)
    return rows, problems
