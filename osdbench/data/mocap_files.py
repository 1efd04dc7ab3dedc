"""Motion capture files -> keypoints in our frame, with the rig, units and up axis found and checked.

Reads BVH files (``bvhio``) of every CMU rig in ``conventions.OURS_FOR_CMU_RIG`` and NVIDIA's AMP-humanoid
``.npy`` clips (numpy + scipy rotations). Nothing about a file is taken on trust from its name:

* **rig**: the first rig of the table whose joint names are all in the file;
* **units**: the median thigh length (hip to knee) in file units is compared with a human thigh
  (0.30-0.60 m) under each candidate unit (metre, centimetre, CMU's 1/0.45 inch, inch); exactly one must
  fit, else :class:`DataError` names the file;
* **up axis**: the axis along which the neck sits above the ankles, on average, by the largest margin;
* **handedness**: with z up, the left hip minus the right hip crossed with up points forward, and the
  knees bend forward of the hip-ankle line; a mirrored file (left and right exchanged) fails this;
* **lead frames** (not capture, dropped and counted): leading frames with both arms held horizontal and then
  a jump to the next pose (a synthetic T-pose some releases prepend), and leading frames whose body heading
  differs from the next frame's by more than :data:`MAX_HEADING_STEP_DEG` (a reference frame: acRNN's
  Indian-dance clips 04, 06, 08, 13 and 14 start with the root's rotation zeroed, 87-180 degrees from the
  first captured frame).

Frame rates are *not* read here: BVH headers of some releases are wrong (Hahne's Daz salsa clips say 120
Hz, the capture is 60 Hz), so the caller passes the rate its manifest records and checks the speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .conventions import OURS, OURS_FOR_CMU_RIG, UP_TO_OURS, JointMap
from .schema import DataError

#: candidate length units -> metres per file unit
UNITS_M = {"m": 1.0, "cm": 0.01, "cmu": 0.0564444, "inch": 0.0254}
THIGH_M = (0.30, 0.60)
#: a frame is a T-pose when the shoulder-elbow-wrist heights agree within this (m), both arms (Hahne's
#: prepended T-pose: 6-7 cm)
TPOSE_TOL_M = 0.10
MAX_TPOSE_FRAMES = 3
#: a leading frame whose heading (the hip line's yaw) differs from the next frame's by more than this is not
#: capture: no one turns 45 degrees between two frames of a >= 24 Hz capture (19 rad/s, 3 turns a second);
#: the fastest turns of the CMU clips here are under 12 degrees a frame at their own rates, bar a few salsa
#: frames (up to 57 degrees at 60 Hz, mid-clip: marker glitches, left alone)
MAX_HEADING_STEP_DEG = 45.0
#: ... and the first captured frame after it moves the keypoints by more than this on average (m)
TPOSE_JUMP_M = 0.05


@dataclass
class MocapClip:
    """Keypoints of one file in our frame: ``points`` (T, K, 3) metres, z up, in ``ids`` order."""

    points: np.ndarray
    ids: list[int]
    rig: str
    units: str
    up: str
    lead_frames: int  # leading frames dropped (a T-pose, a reference frame)
    forward_check: float  # mean of the two handedness tests (> 0: left is left)


def detect_rig(names: set[str], path: Path) -> str:
    for rig, table in OURS_FOR_CMU_RIG.items():
        if set(table) <= names:
            return rig
    raise DataError(f"{path}: field 'HIERARCHY': no known rig has all its joints here; the rigs osdbench reads "
                    f"are {', '.join(OURS_FOR_CMU_RIG)} (osdbench/data/conventions.py OURS_FOR_CMU_RIG); add "
                    "the file's joint names there")


def _col(jmap: JointMap, name: str) -> int:
    return jmap.ids.index(OURS[name])


def detect_units(raw: np.ndarray, jmap: JointMap, path: Path) -> str:
    thigh = np.median(np.linalg.norm(raw[:, _col(jmap, "l_hip")] - raw[:, _col(jmap, "l_knee")], axis=-1))
    fits = [u for u, m in UNITS_M.items() if THIGH_M[0] <= thigh * m <= THIGH_M[1]]
    if len(fits) != 1:
        raise DataError(f"{path}: field 'OFFSET': median thigh length {thigh:.3g} file units fits "
                        f"{fits or 'no'} unit of {list(UNITS_M)} (a human thigh is 0.30-0.60 m); convert the "
                        "file to metres or centimetres")
    return fits[0]


def detect_up(raw: np.ndarray, jmap: JointMap) -> str:
    ankles = raw[:, [_col(jmap, "l_ankle"), _col(jmap, "r_ankle")]].mean(1)
    rise = (raw[:, _col(jmap, "neck")] - ankles).mean(0)
    axis = int(np.argmax(np.abs(rise)))
    return ("" if rise[axis] > 0 else "-") + "xyz"[axis]


def handedness(points: np.ndarray, jmap: JointMap) -> float:
    """> 0 when left is left in (T, K, 3) z-up points: (l_hip - r_hip) x up and the knees' bend agree on
    forward. Returns the cosine between the two forward estimates, averaged over frames with a bent knee."""
    up = np.array([0.0, 0.0, 1.0])
    lateral = points[:, _col(jmap, "l_hip")] - points[:, _col(jmap, "r_hip")]
    forward_hips = np.cross(lateral, up)
    bends = []
    for side in ("l", "r"):
        hip, knee, ankle = (points[:, _col(jmap, f"{side}_{j}")] for j in ("hip", "knee", "ankle"))
        bends.append(knee - (hip + ankle) / 2)
    bend = sum(bends)
    bend[:, 2] = 0.0
    size = np.linalg.norm(bend, axis=-1)
    bent = size > 0.02
    if not bent.any():
        return 0.0
    cos = (forward_hips[bent] * bend[bent]).sum(-1) / (np.linalg.norm(forward_hips[bent], axis=-1) * size[bent])
    return float(np.mean(cos))


def tpose_frames(points: np.ndarray, jmap: JointMap) -> int:
    """Number of leading T-pose frames (both arms horizontal) in (T, K, 3) z-up points."""
    flat = np.ones(len(points), bool)
    for side in ("l", "r"):
        z = points[:, [_col(jmap, f"{side}_{j}") for j in ("shoulder", "elbow", "wrist")], 2]
        flat &= np.ptp(z, axis=1) < TPOSE_TOL_M
    n = 0
    while n < min(MAX_TPOSE_FRAMES, len(points) - 1) and flat[n]:
        n += 1
    # a prepended T-pose is followed by a jump to the first captured pose; a dancer's raised arms are not
    jump = np.linalg.norm(points[n] - points[n - 1], axis=-1).mean() if n else 0.0
    return n if jump > TPOSE_JUMP_M else 0


def heading(points: np.ndarray, jmap: JointMap) -> np.ndarray:
    """(T,) yaw (rad) of the hip line (left hip - right hip) of (T, K, 3) z-up points."""
    lateral = points[:, _col(jmap, "l_hip")] - points[:, _col(jmap, "r_hip")]
    return np.arctan2(lateral[:, 1], lateral[:, 0])


def lead_frames(points: np.ndarray, jmap: JointMap) -> int:
    """Number of leading frames of (T, K, 3) z-up points that are not capture: a T-pose run
    (:func:`tpose_frames`), then any frames whose heading jumps by more than :data:`MAX_HEADING_STEP_DEG` to
    the next frame's (at most :data:`MAX_TPOSE_FRAMES` in all)."""
    n = tpose_frames(points, jmap)
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading(points, jmap)))))  # wrapped to [0, pi]
    while n < min(MAX_TPOSE_FRAMES, len(points) - 1) and turn[n] > np.radians(MAX_HEADING_STEP_DEG):
        n += 1
    return n


def to_ours(raw: np.ndarray, jmap: JointMap, rig: str, path: Path) -> MocapClip:
    """(T, K, 3) joint positions in file units and axes -> :class:`MocapClip` (checked)."""
    units = detect_units(raw, jmap, path)
    up = detect_up(raw, jmap)
    points = raw * UNITS_M[units] @ UP_TO_OURS[up].T
    check = handedness(points, jmap)
    if check < 0:
        raise DataError(f"{path}: field 'HIERARCHY': the left and right joints look exchanged (the knees bend "
                        f"backwards of the left-right axis; cosine {check:.2f}); check the rig's joint map in "
                        "conventions.OURS_FOR_CMU_RIG")
    n = lead_frames(points, jmap)
    return MocapClip(points[n:], jmap.ids, rig, units, up, n, check)


#: the channel names a BVH may use (the format's six; bvhio reads no others)
BVH_CHANNELS = frozenset(f"{axis}{kind}" for axis in "XYZ" for kind in ("position", "rotation"))
#: the most frames a BVH may declare (over 11 hours at 25 Hz): more is a damaged header, not a recording
BVH_MAX_FRAMES = 1_000_000


def check_bvh(path: Path) -> int:
    """Check a BVH file against the format before any parser reads it (bvhio loops forever on a file with no
    ``MOTION`` section or fewer data lines than ``Frames:``); returns its frame count. Every problem is one
    :class:`DataError` naming the file, the field and the fix."""
    fix = "export the BVH again from its source"
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a text BVH file (binary content); give a .bvh exported as text, or "
                        "--format auto for a .npz / .npy") from None
    lines = text.splitlines()
    if not lines or lines[0].strip() != "HIERARCHY":
        raise DataError(f"{path}: field 'HIERARCHY': the file does not start with it; not a BVH file ({fix})")
    try:
        motion = next(i for i, line in enumerate(lines) if line.strip() == "MOTION")
    except StopIteration:
        raise DataError(f"{path}: field 'MOTION': missing; the file has a skeleton but no motion ({fix})") from None
    n_channels = 0
    for i, line in enumerate(lines[1:motion], start=2):
        words = line.split()
        if words[:1] == ["CHANNELS"]:
            try:
                count = int(words[1])
            except (IndexError, ValueError):
                raise DataError(f"{path}: line {i}: field 'CHANNELS': no channel count ({fix})") from None
            names = words[2:]
            unknown = sorted(set(names) - BVH_CHANNELS)
            if unknown or len(names) != count:
                what = f"unknown channel(s) {', '.join(unknown)}" if unknown else \
                    f"{count} channels declared, {len(names)} named"
                raise DataError(f"{path}: line {i}: field 'CHANNELS': {what}; a BVH channel is one of "
                                f"{', '.join(sorted(BVH_CHANNELS))}")
            n_channels += count
    header = {}
    for key in ("Frames:", "Frame Time:"):
        line = lines[motion + 1 + len(header)] if motion + 1 + len(header) < len(lines) else ""
        if not line.strip().startswith(key):
            raise DataError(f"{path}: field '{key[:-1]}': missing after MOTION ({fix})")
        header[key] = line.split(":", 1)[1].strip()
    try:
        frames, frame_time = int(header["Frames:"]), float(header["Frame Time:"])
    except ValueError:
        raise DataError(f"{path}: field 'Frames' / 'Frame Time': {header['Frames:']!r} / {header['Frame Time:']!r} "
                        f"are not a whole number and a number of seconds ({fix})") from None
    if not 1 <= frames <= BVH_MAX_FRAMES:
        raise DataError(f"{path}: field 'Frames': {frames}; expected 1 to {BVH_MAX_FRAMES} frames ({fix})")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise DataError(f"{path}: field 'Frame Time': {frame_time!r}; expected seconds per frame > 0, e.g. 0.04")
    data = [line for line in lines[motion + 3:] if line.strip()]
    if len(data) < frames:
        raise DataError(f"{path}: field 'MOTION': 'Frames: {frames}' but {len(data)} data lines; set Frames to "
                        f"{len(data)} or {fix}")
    values = np.array(" ".join(data[:frames]).split())
    if len(values) != frames * n_channels:
        raise DataError(f"{path}: field 'MOTION': {len(values)} values for {frames} frames of {n_channels} channels; "
                        f"every frame needs one value per channel ({fix})")
    try:
        numbers = values.astype(np.float64)
    except ValueError:
        raise DataError(f"{path}: field 'MOTION': a value that is not a number ({fix})") from None
    if not np.isfinite(numbers).all():
        bad = int(np.flatnonzero(~np.isfinite(numbers))[0]) // max(n_channels, 1)
        raise DataError(f"{path}: field 'MOTION': NaN or infinite values (first at frame {bad}); {fix}")
    return frames


def read_bvh(path: Path) -> MocapClip:
    """A BVH file of any rig in ``OURS_FOR_CMU_RIG`` -> its keypoints in our frame (checked first:
    :func:`check_bvh`)."""
    import bvhio

    check_bvh(path)
    root = bvhio.readAsHierarchy(str(path))
    joints = {j[0].Name: j[0] for j in root.layout()}
    rig = detect_rig(set(joints), path)
    table = OURS_FOR_CMU_RIG[rig]
    jmap = JointMap(tuple(table), table)
    order = [jmap.names[src[0]] for src in jmap.sources]
    raw = np.empty((len(root.Keyframes), len(order), 3))
    for f in range(len(raw)):
        root.loadPose(f)
        raw[f] = [np.asarray(joints[n].PositionWorld, dtype=np.float64) for n in order]
    return to_ours(raw, jmap, rig, path)


def read_amp(path: Path) -> tuple[MocapClip, float]:
    """NVIDIA poselib SkeletonMotion ``.npy`` -> (its keypoints in our frame, its fps)."""
    from scipy.spatial.transform import Rotation

    from osdbench.plumbing.safe_files import load_numpy

    try:
        d = load_numpy(path).item()
    except ValueError as e:
        raise DataError(str(e)) from None
    names = list(d["skeleton_tree"]["node_names"])
    parents = np.asarray(d["skeleton_tree"]["parent_indices"]["arr"])
    local_t = np.asarray(d["skeleton_tree"]["local_translation"]["arr"], dtype=np.float64)
    rot = np.asarray(d["rotation"]["arr"], dtype=np.float64)  # (T, bodies, 4) xyzw, local
    root_t = np.asarray(d["root_translation"]["arr"], dtype=np.float64)
    g_rot: list = [None] * len(names)
    g_pos = np.zeros(rot.shape[:2] + (3,))
    for b in range(len(names)):  # parents precede children in poselib's order
        r = Rotation.from_quat(rot[:, b])
        if parents[b] < 0:
            g_rot[b], g_pos[:, b] = r, root_t
        else:
            g_rot[b] = g_rot[parents[b]] * r
            g_pos[:, b] = g_pos[:, parents[b]] + g_rot[parents[b]].apply(local_t[b])
    table = OURS_FOR_CMU_RIG["amp"]
    jmap = JointMap(tuple(table), table)
    raw = g_pos[:, [names.index(jmap.names[src[0]]) for src in jmap.sources]]
    return to_ours(raw, jmap, "amp", path), float(d["fps"])
