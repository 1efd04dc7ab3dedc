"""What the real-protocol loaders share: recordings, their clock, the ground-truth fit, ``data check``.

A loader (``h36m.py``, ``fit3d.py``, ``sportspose.py``) lists the recordings its protocol expects
(:class:`Entry`, one per subject x action x camera) and reads one into a :class:`RawRecording`: the
dataset's joints already in our world frame (metres, z up; ``conventions.py``), the TRACE observation
(``trace.py``) on the same frames with its ``valid`` mask, each row's 0-based video frame and, where the
dataset ships one, each row's time on its own clock. :func:`assemble` turns that into a
:class:`~osdbench.data.schema.Sequence`:

1. **time** to ``dataset.fps``: a recording with timestamps (SportsPose's ``_timing.pkl``) is resampled
   on them (:func:`on_clock`; ``source_fps`` is then only a fallback, and a clock that disagrees with it by
   more than 5 % is reported); otherwise **decimation** keeping the frames the authors keep
   (``decimation_offset``: their ``data_gen.py`` keeps the odd 0-based frames of the 50 Hz recordings); a
   file that is already subsampled keeps its frames when its step is the decimation step, and is refused
   when it is coarser than ``dataset.fps`` (stock h36m-fetch keeps every 5th or 64th frame);
2. the ground-truth q fitted to the measured keypoints by the batched IK of ``ik.py`` with the feet held to
   the floor (``dataset.ik_feet``; measured keypoints keep their measured positions, the others come from
   the fit);
3. contact labels by the paper's rule on the 25 Hz keypoints when the feet are measured (Human3.6M) or the
   fitted feet pass the floor check (``ik_feet.accept_*``), else the stance found from the measured joints
   (and a warning). The foot terms apply where the dataset does not measure the foot and toe points.

Alignment (whole recording at its first frame, then windows) is ``dataset.align: recording`` in
``windows.py``, as for every dataset.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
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
    times: np.ndarray | None = None        # (T,) seconds on the recording's own clock, or None (frames / video_fps)
    sole_height: np.ndarray | None = None  # (T, 2) lowest measured foot-point height per foot (left, right), or None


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


CLOCK_TOLERANCE = 0.05  # a clock more than 5 % off the configured rate is reported


def check_clock(times: np.ndarray, source_fps: float, source: Path, fld: str) -> np.ndarray:
    """Timestamps (T,) in seconds, validated (finite, increasing), from 0; warns when their mean rate
    differs from ``dataset.source_fps`` by more than 5 %."""
    times = np.asarray(times, np.float64).reshape(-1)
    if not np.isfinite(times).all():
        raise DataError(f"{source}: field '{fld}': non-finite timestamps")
    step = np.diff(times)
    if len(step) and (step <= 0).any():
        raise DataError(f"{source}: field '{fld}': timestamps not increasing (at row {int(np.argmax(step <= 0)) + 1})")
    if len(step):
        rate = len(step) / float(times[-1] - times[0])  # the mean rate: robust to jitter of single steps
        if abs(rate / source_fps - 1.0) > CLOCK_TOLERANCE:
            log.warning("%s: field '%s': the recording's clock runs at %.1f Hz but dataset.source_fps is %g; the "
                        "timestamps are used (dataset.timing=source_fps reads every row 1/source_fps apart)",
                        source, fld, rate, source_fps)
    return times - times[0]


def on_clock(raw: RawRecording, fps: float):
    """Resample a recording with timestamps to ``fps`` on its own clock: (joints (N, J, 3), observation
    (N, 67), valid (N,), sole_height (N, 2) or None). Joints and sole heights are interpolated linearly,
    the observation as a state (slerp for the root rotation); a resampled row is valid when both rows it
    lies between are."""
    from .windows import interp_rows, resample_q

    t = raw.times
    t_out = np.arange(int(np.floor(t[-1] * fps + 1e-9)) + 1) / fps
    joints = interp_rows(t_out, t, raw.joints)
    right = np.clip(np.searchsorted(t, t_out, side="left"), 0, len(t) - 1)
    left = np.clip(np.searchsorted(t, t_out, side="right") - 1, 0, len(t) - 1)
    valid = raw.valid[left] & raw.valid[right]
    sole = None if raw.sole_height is None else interp_rows(t_out, t, raw.sole_height)
    return joints, resample_q(raw.observation, t, t_out), valid, sole


def ground_truth(points: np.ndarray, joint_map: JointMap, d, fps: float,
                 sole_height: np.ndarray | None = None, keep_measured: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Measured keypoints (T, K, 3) in ``joint_map.ids`` order -> (q (T, 67) fitted by IK, keypoints
    (T, 26, 3), contacts (T, 2), fit report); ``d`` is the dataset config (``ik_iters``, ``ik_feet``).
    ``keep_measured``: the measured keypoints replace the fitted ones (else every keypoint is the fit's,
    ``ik.keypoints_of(q, report["bone_log_scale"])``)."""
    from .ik import ANKLE_KEYPOINTS, SOLE_KEYPOINTS, FeetTerms, feet_report, fit_clip, stance_from_joints

    f = d.ik_feet
    ankles = points[:, [joint_map.ids.index(k) for k in ANKLE_KEYPOINTS]]
    stance = stance_from_joints(ankles, fps, float(f.stance_height), float(f.stance_speed), sole_height)
    measured = all(k in joint_map.ids for pts in SOLE_KEYPOINTS for k in pts)  # Human3.6M measures toe and foot
    feet = FeetTerms.from_config(f, stance, sole_height) if bool(f.enabled) and not measured else None
    q, kp, log_scale, resid = fit_clip(points, joint_map.ids, iters=int(d.ik_iters), feet=feet)
    if keep_measured:
        kp[:, joint_map.ids] = points
    report = {"ik_residual_mm": round(1000 * resid, 1), **feet_report(kp, stance),
              "bone_log_scale": [round(float(s), 4) for s in log_scale]}
    labels = contact_labels(kp)
    report["contact_agreement_%"] = round(100 * float((labels == stance).mean()), 1)
    passes = measured or (report["stance_floor_p95_mm"] <= float(f.accept_stance_mm)
                          and report["below_floor_mm"] <= float(f.accept_below_mm))
    report["contacts_from"] = ("measured feet" if measured else "fitted feet") if passes else "measured stance"
    return q, kp, (labels if passes else stance.astype(np.float64)), report


def assemble(raw: RawRecording, cfg) -> Sequence:
    d = cfg.dataset
    fps = float(d.fps)
    ratio = raw.video_fps / fps
    if raw.times is None and abs(ratio - round(ratio)) > 1e-6:  # no integer decimation: resample on the frames' times
        decimation(raw.frames, raw.video_fps, fps, int(d.decimation_offset), raw.source)  # validates the frames
        raw = replace(raw, times=(raw.frames - raw.frames[0]) / raw.video_fps)
    if raw.times is not None:
        joints, observation, valid, sole = on_clock(raw, fps)
        rate = fps
    else:
        keep, rate = decimation(raw.frames, raw.video_fps, fps, int(d.decimation_offset), raw.source)
        joints, observation, valid = raw.joints[keep], raw.observation[keep], raw.valid[keep]
        sole = None if raw.sole_height is None else raw.sole_height[keep]
    if len(joints) < 2:
        raise DataError(f"{raw.source}: field 'frame': fewer than 2 frames left after resampling to {fps:g} Hz")
    q, kp, contacts, fit = ground_truth(raw.joint_map(joints), raw.joint_map, d, rate, sole)
    if fit["contacts_from"] != "fitted feet":
        log.warning("%s: the fitted feet miss the floor (lowest point during stance %.0f mm, %.0f mm below it); "
                    "contacts come from the measured stance", raw.source, fit["stance_floor_p95_mm"],
                    fit["below_floor_mm"])
    meta = dict(raw.meta, trace_valid_fraction=round(float(valid.mean()), 4), **fit)
    return Sequence(q, kp, observation, contacts, rate, meta, valid.astype(np.float64))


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
            row["status"] = "missing" if ": file not found" in str(err) else "bad"  # not "signature not found"
            problems.append(str(err))
        else:
            step = np.diff(raw.frames)
            row.update(frames=len(raw.frames), frame_step=int(step[0]) if len(step) else 0,
                       clock=raw.meta.get("clock", f"{raw.video_fps:g} Hz"),
                       trace_detected=f"{100 * raw.valid.mean():.1f}%", status="ok",
                       trace_file=raw.meta.get("trace_file", ""))
            if raw.valid.mean() < 0.5:
                row["status"] = "sparse"
                problems.append(f"{e.name}: TRACE detected the subject in only {100 * raw.valid.mean():.0f}% of "
                                "the frames; check the tracked person (dataset.trace_track)")
        rows.append(row)
    return rows, list(dict.fromkeys(problems))  # a file shared by several cameras is one problem, said once
