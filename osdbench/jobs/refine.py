"""``osdbench refine INPUT -o OUTPUT [--model default|RUN_DIR]``: a trained row over a user's own estimator output.

The row is the shipped default model (``osdbench/models/default``, ``docs/models.md``: nothing to train) unless
``--model`` names another shipped model, a model folder (``osdbench model export``) or a run folder
(``runs/<name>/seed<k>/`` of ``osdbench run``).

Inputs (``read_input``; ``--format`` names the layout, ``auto`` finds it from the shape):

* a TRACE result ``.npz`` (``np.savez(path, outputs=dict, ...)``, camera frame; ``--up-axis`` names the
  camera's up direction, ``-y`` for an image camera);
* a generic ``.npz`` / ``.npy`` of states (T, 67) (our layout, z up), or of joints in metres (``--up-axis``
  for their up direction): Human3.6M's 17 (``h36m17``), COCO's 17 (``coco17``: the 17 COCO keypoints in 3D;
  told from Human3.6M's by joints 1 and 2, COCO's eyes) or SMPL's 24 body joints (``smpl24``), turned into
  states by the same batched IK that retargets the CMU clips. A ``.npz`` names its array ``q`` / ``states``
  or ``joints3d`` / ``joints`` / ``keypoints`` (or holds exactly one array);
* a ``.bvh`` of any rig in ``conventions.OURS_FOR_CMU_RIG`` (the CMU releases' rigs and osdbench's own
  OUTPUT.bvh), its units and up axis found from the file (``mocap_files``; ``--fps`` gives its rate: some
  releases' headers are wrong).

Joints input keeps the person's bones the IK fits (per-bone log scales): the loop, the refined keypoints and
the BVH's offsets use them (``model.skeleton=subject``; a row trained before that key uses the average bones).
The sequence is resampled from ``--fps`` to the row's rate (joints before the IK, so a 50 Hz input is
fitted at 25 Hz), placed on the ground (the 5th percentile of
its lowest foot point, on its own skeleton, at z = 0) and aligned at frame 0 as the benchmark's recordings
are; the outputs are shifted back horizontally and, with ``--ground refined`` (default), put on the input's
floor (their lowest foot point where the input's is, the median over frames: ``foot_height_offset``);
``--ground physics`` keeps the loop's heights (the
``observation`` saved beside them is the grounded input). Writes ``OUTPUT.npz`` (refined ``q`` (T, 67),
``keypoints`` (T, 26, 3), the ``observation`` it read and its ``input_keypoints`` (T, 26, 3), ``fps``,
``bone_offsets`` (26, 3) of the skeleton),
``OUTPUT.bvh`` (the proxy character, Y up, centimetres, Z-X-Y Euler channels as our joints: Blender and
``bvhio`` read it) and ``OUTPUT.png``
(observation vs refined: root path, lowest foot point height).

The row runs forward over the recording and again backward, the two met halfway at every frame
(``--passes 2``, default: :mod:`osdbench.method.two_pass`, an offline smoother that cancels a causal filter's
lag); ``--passes 1`` is the forward pass alone, as the row runs online (``OnlineTracker``).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from osdbench.core import state
from osdbench.core.metrics import FOOT_POINTS
from osdbench.core.skeleton import KEYPOINT_JOINT, KEYPOINT_NAMES, KEYPOINT_PARENTS, N_KEYPOINTS
from osdbench.data import foot_cleanup
from osdbench.data.contacts import foot_height_offset, ground_height
from osdbench.data.conventions import COCO17, H36M17, SMPL24, UP_TO_OURS, up_rotation
from osdbench.data.schema import DataError
from osdbench.method import two_pass
from osdbench.plumbing import outputs
from osdbench.simulators.kinematics import ForwardKinematics

MIN_FRAMES = 10
STATE_KEYS = ("q", "states")
JOINT_KEYS = ("joints3d", "joints", "keypoints")
#: our world (z up, y forward) -> BVH (Y up, facing +Z), the inverse of the CMU reader's map (a proper rotation)
TO_BVH = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])


def _array_of(path: Path, z) -> tuple[str, np.ndarray]:
    keys = list(z.keys()) if hasattr(z, "keys") else []
    for k in STATE_KEYS + JOINT_KEYS:
        if k in keys:
            return k, np.asarray(z[k])
    if len(keys) == 1:
        return keys[0], np.asarray(z[keys[0]])
    raise DataError(f"{path}: no array named {', '.join(STATE_KEYS + JOINT_KEYS)} (keys: {', '.join(keys)}); "
                    "save states as q=(T, 67) or joints as joints3d=(T, J, 3)")


def read_numpy(path: Path):
    """A ``.npy`` array or a ``.npz`` archive's members, with nothing a pickle in it names run
    (:func:`osdbench.plumbing.safe_files.load_numpy`); every failure is a :class:`DataError` naming the file."""
    from osdbench.plumbing.safe_files import load_numpy

    if path.is_dir():
        raise DataError(f"{path}: a folder, not a file; name the .npz / .npy / .bvh file to refine")
    try:
        return load_numpy(path)
    except PermissionError as e:
        raise DataError(f"{path}: not readable ({e.strerror}); check its permissions") from None
    except ValueError as e:
        raise DataError(str(e)) from None


def _real_numbers(path: Path, field: str, arr) -> np.ndarray:
    """``arr`` as float64, refusing what is not real numbers (strings, objects, complex values)."""
    arr = np.asarray(arr)
    if arr.dtype.kind not in "biuf":
        what = {"c": "complex numbers", "U": "text", "S": "bytes", "O": "Python objects"}.get(arr.dtype.kind,
                                                                                            f"dtype {arr.dtype}")
        raise DataError(f"{path}: field {field!r}: holds {what}; expected real numbers (float) in metres")
    return arr.astype(np.float64)


#: joint layouts refine reads (``--format``), by name: their order and our keypoint for each joint
JOINT_FORMATS = {"h36m17": H36M17, "smpl24": SMPL24, "coco17": COCO17}
FORMATS = ("auto", "states", *JOINT_FORMATS, "bvh", "trace")


@dataclass
class Input:
    """What :func:`read_input` read, in our world frame (z up): ``values`` are states (T, 67) or joints
    (T, J, 3) in ``kind``'s order (for ``bvh``: our keypoints ``ids``, already in metres), ``valid`` (T,) the
    observed frames (TRACE) or None."""

    values: np.ndarray
    kind: str           # states | trace | h36m17 | smpl24 | coco17 | bvh
    valid: np.ndarray | None = None
    ids: list[int] | None = None

    @property
    def joints(self) -> bool:
        return self.kind in JOINT_FORMATS or self.kind == "bvh"


def joint_format_of(arr: np.ndarray, path) -> str:
    """The layout of (T, J, 3) joints by shape: 24 -> SMPL; 17 -> Human3.6M's, or COCO's when joints 1 and 2
    (COCO's eyes; Human3.6M's right hip and knee) sit within 20 cm of each other in most frames."""
    if arr.shape[1] == SMPL24.n_joints:
        return "smpl24"
    if arr.shape[1] == H36M17.n_joints:
        gap = np.median(np.linalg.norm(arr[:, 1] - arr[:, 2], axis=-1))
        return "coco17" if gap < 0.2 * _scale_to_m(arr) else "h36m17"
    raise DataError(f"{path}: joints of shape {arr.shape}; expected (T, 17, 3) (Human3.6M or COCO order), "
                    "(T, 24, 3) (SMPL's joints) or states (T, 67); --format names the layout")


def _scale_to_m(arr: np.ndarray) -> float:
    """File units per metre, guessed from the body's extent (for the layout test only; --units decides)."""
    extent = float(np.median(np.ptp(arr, axis=1).max(-1)))
    return next((1.0 / f for f in UNITS.values() if BODY_EXTENT_M[0] <= extent * f <= BODY_EXTENT_M[1]), 1.0)


def read_input(path: str | Path, up_axis: str, fmt: str = "auto") -> Input:
    """The sequence in our world frame (z up): states, joints of a named layout (``fmt``, or found from the
    shape: :func:`joint_format_of`), a BVH file (any rig of ``OURS_FOR_CMU_RIG``, osdbench's own included:
    units and up axis found and checked by ``mocap_files``) or a TRACE result."""
    path = Path(path)
    if fmt not in FORMATS:
        raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if not path.exists():
        raise DataError(f"{path}: file not found")
    if path.suffix == ".bvh" or fmt == "bvh":
        from osdbench.data.mocap_files import read_bvh

        clip = read_bvh(path)
        points = clip.points
        if clip.rig == "osdbench" and clip.up == "y":
            # our own OUTPUT.bvh faces the character +Z (TO_BVH, the BVH habit); the generic y-up reading
            # (UP_TO_OURS) turns that to -y: undo both, so a refined recording reads back where it was
            points = points @ (TO_BVH.T @ UP_TO_OURS["y"].T).T
        return Input(points, "bvh", ids=list(clip.ids))
    if path.suffix not in (".npz", ".npy"):
        raise DataError(f"{path}: unknown format {path.suffix!r}; expected a TRACE .npz, a .npz / .npy of "
                        "states (T, 67) or joints (T, 17 | 24, 3), or a .bvh")
    z = read_numpy(path)
    rot = up_rotation(up_axis, "--up-axis")
    if path.suffix == ".npz" and "outputs" in z.keys():
        from osdbench.data.trace import read_trace, smpl_to_q, video_frames

        tr = read_trace(path, video_frames(path))
        q = smpl_to_q(tr.cam_trans, tr.thetas, rot, lambda p: p @ rot.T)
        return Input(q, "trace", tr.valid.astype(np.float64))
    field, arr = ("array", z) if path.suffix == ".npy" else _array_of(path, z)
    arr = _real_numbers(path, field, arr)
    if arr.ndim in (2, 3) and len(arr) < MIN_FRAMES:  # before any statistic of the frames is taken
        raise DataError(f"{path}: field {field!r}: {len(arr)} frame(s); refine needs at least {MIN_FRAMES}")
    if arr.ndim == 2 and arr.shape[1] == state.Q_DIM and fmt in ("auto", "states"):
        kind = "states"
        if up_axis != "z":
            raise ValueError(f"{path}: states (T, 67) are in our frame (z up) by definition; drop --up-axis")
    elif arr.ndim == 3 and arr.shape[2] == 3 and fmt not in ("states", "trace"):
        kind = joint_format_of(arr, path) if fmt == "auto" else fmt
        if arr.shape[1] != JOINT_FORMATS[kind].n_joints:
            raise DataError(f"{path}: field {field!r}: shape {arr.shape}; --format {kind} has "
                            f"{JOINT_FORMATS[kind].n_joints} joints")
        arr = arr @ rot.T
    else:
        raise DataError(f"{path}: field {field!r}: shape {arr.shape}; expected states (T, 67) or joints (T, 17, 3) "
                        "(Human3.6M or COCO order) or (T, 24, 3) (SMPL) in metres")
    if not np.isfinite(arr).all():
        raise DataError(f"{path}: field {field!r}: non-finite values (first bad frame "
                        f"{int(np.flatnonzero(~np.isfinite(arr.reshape(len(arr), -1)).all(1))[0])})")
    return Input(arr, kind)


#: mean IK residual (m) above which refine warns that the joints may be in another order, unit or frame
IK_RESIDUAL_WARNING = 0.02


def to_states(seq: Input, fps: float, iters: int = 400) -> tuple[np.ndarray, np.ndarray | None]:
    """States (T, 67) and the person's bone log scales (26,) from what :func:`read_input` returned: joints
    are mapped to our keypoints by name (``conventions``: Human3.6M's order puts the right leg first) and
    fitted by the batched IK (``osdbench.data.ik``), bones included, with the real datasets' foot terms where
    the input has no foot points (:func:`foot_terms`); a mean residual above 2 cm is reported. States come
    with no skeleton (None: the average proxy). ``fps``: the input's frame rate (the stance rule's speeds)."""
    if not seq.joints:
        return seq.values, None
    if seq.kind == "bvh":
        target, ids = seq.values, seq.ids
    else:
        jmap = JOINT_FORMATS[seq.kind]
        target, ids = jmap(seq.values), jmap.ids
    feet, floor = foot_terms(target, ids, fps)
    target = target - np.r_[0.0, 0.0, floor]
    q, log_scale, resid = fit_long(target, ids, iters, feet=feet)
    q = q.copy()
    q[:, state.ROOT_HEIGHT] += floor
    if resid > IK_RESIDUAL_WARNING:
        swapped = sides_swapped(target, ids)
        cause = (f"the left and right {swapped[2]} look exchanged (the fit with them swapped is "
                 f"{swapped[1] * 1000:.0f} mm against {swapped[0] * 1000:.0f}): check the joint order (--format)"
                 if swapped[1] < 0.6 * swapped[0] else
                 "the joints are noisy (exchanging left and right does not fit them better); if they should be "
                 "clean, check the units (--units) and --up-axis")
        print(f"warning: the {seq.kind} joints fit the proxy with a mean residual of {resid * 1000:.0f} mm: {cause}",
              flush=True)
    return q, log_scale


#: frames and IK steps of :func:`sides_swapped`'s two quick fits (a check, not the fit refine uses)
SWAP_CHECK_FRAMES, SWAP_CHECK_STEPS = 40, 200


#: the keypoint names each side-exchange check swaps between l_ and r_ (:func:`sides_swapped`)
SWAP_GROUPS = {"legs": ("hip", "knee", "ankle", "foot", "toe"), "arms": ("neck_base", "shoulder", "elbow", "wrist",
                                                                        "hand")}


def sides_swapped(target: np.ndarray, ids: list[int]) -> tuple[float, float, str]:
    """(mean residual as given, the best mean residual with the left and right joints exchanged, which: ``legs``,
    ``arms`` or ``legs and arms``), in metres, of quick fits (:data:`SWAP_CHECK_STEPS` IK steps on
    :data:`SWAP_CHECK_FRAMES` frames spread over the recording) of joints (T, K, 3) at our keypoints ``ids``: a
    file whose sides are exchanged fits far better swapped back; noisy joints fit no better."""
    from osdbench.data.ik import fit_clip

    rows = np.linspace(0, len(target) - 1, min(len(target), SWAP_CHECK_FRAMES)).round().astype(int)
    sample = target[rows]
    flip = {"l_": "r_", "r_": "l_"}

    def swapped_fit(parts: tuple[str, ...]) -> float:
        names = [KEYPOINT_NAMES[k] for k in ids]
        mirrored = [KEYPOINT_NAMES.index(flip[n[:2]] + n[2:]) if n[:2] in flip and n[2:] in parts else k
                    for n, k in zip(names, ids)]
        order = np.argsort(mirrored)  # fit_clip reads the targets in ids' order: the swapped ids, sorted
        return fit_clip(sample[:, order], [mirrored[i] for i in order], iters=SWAP_CHECK_STEPS)[3]

    as_given = fit_clip(sample, ids, iters=SWAP_CHECK_STEPS)[3]
    legs, arms = SWAP_GROUPS["legs"], SWAP_GROUPS["arms"]
    tried = {"legs": swapped_fit(legs), "arms": swapped_fit(arms), "legs and arms": swapped_fit(legs + arms)}
    which = min(tried, key=tried.get)
    return as_given, tried[which], which


def foot_terms(target: np.ndarray, ids: list[int], fps: float):
    """(foot terms or None, floor height in metres) for joints (T, K, 3) at our keypoints ``ids``. Without
    measured foot and toe points (Human3.6M-17, COCO, SMPL's ankles, the BVH rigs) the IK cannot see how a
    foot is turned, and a free foot points its toes down (the refined body then grounds on them, centimetres
    high): the fit gets the foot terms the real datasets' ground truth gets (``configs/dataset/ik_feet``: no
    foot point below the floor, a planted foot flat and still), with the floor put under the lower ankle's 5th
    percentile (the proxy's ankle lies level with its foot points) and the stance found from the ankles."""
    from omegaconf import OmegaConf

    from osdbench.data.ik import ANKLE_KEYPOINTS, SOLE_KEYPOINTS, FeetTerms, stance_from_joints
    from osdbench.plumbing.config import config_dir

    if all(k in ids for pts in SOLE_KEYPOINTS for k in pts) or not all(k in ids for k in ANKLE_KEYPOINTS):
        return None, 0.0
    c = OmegaConf.load(config_dir() / "dataset" / "ik_feet" / "default.yaml")
    if not bool(c.enabled):
        return None, 0.0
    ankles = target[:, [ids.index(k) for k in ANKLE_KEYPOINTS]]  # (T, 2, 3)
    floor = float(np.percentile(ankles[..., 2].min(-1), 5))
    grounded = ankles - np.r_[0.0, 0.0, floor]
    stance = stance_from_joints(grounded, float(fps), float(c.stance_height), float(c.stance_speed))
    return FeetTerms.from_config(c, stance, None), floor


def _resampled(q: np.ndarray, valid, fps_in: float, fps_out: float):
    from osdbench.data.schema import Sequence
    from osdbench.data.windows import resample

    t = len(q)
    seq = Sequence(q, np.zeros((t, N_KEYPOINTS, 3)), q, np.zeros((t, 2)), float(fps_in), {}, valid)
    out = resample(seq, float(fps_out))
    return out.observation, out.valid


def write_bvh(path: Path, q: np.ndarray, offsets: np.ndarray, fps: float) -> Path:
    """The proxy character's motion as BVH: our keypoint tree, offsets (26, 3) (metres, parent frames), our
    Z-X-Y joint Euler angles as ``Zrotation Xrotation Yrotation`` channels; the world turned Y up
    (:data:`TO_BVH`), centimetres."""
    children = {k: [c for c in range(N_KEYPOINTS) if KEYPOINT_PARENTS[c] == k] for k in range(N_KEYPOINTS)}
    cm = 100.0
    lines = ["HIERARCHY"]

    def emit(k: int, depth: int) -> None:
        pad = "  " * depth
        off = " ".join(f"{v * cm:.6f}" for v in offsets[k])
        if k == 0:
            lines.extend([f"ROOT {KEYPOINT_NAMES[k]}", "{", f"  OFFSET {off}",
                          "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"])
        elif KEYPOINT_JOINT[k] < 0:
            lines.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {off}", f"{pad}}}"])
            return
        else:
            lines.extend([f"{pad}JOINT {KEYPOINT_NAMES[k]}", f"{pad}{{", f"{pad}  OFFSET {off}",
                          f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation"])
        for c in children[k]:
            emit(c, depth + 1)
        lines.append(f"{pad}}}")

    emit(0, 0)
    qt = torch.from_numpy(q)
    root_rot = TO_BVH @ state.quat_to_matrix(state.root_quat(qt)).numpy()
    root_euler = np.degrees(state.matrix_to_euler_zxy(torch.from_numpy(root_rot)).numpy())
    root_pos = q[:, state.ROOT_POS] @ TO_BVH.T * cm
    ang = np.degrees(q[:, state.JOINT_ANGLES].reshape(len(q), -1, 3))
    order = []  # joints in the hierarchy's depth-first order
    stack = [0]
    while stack:
        k = stack.pop()
        if k != 0 and KEYPOINT_JOINT[k] >= 0:
            order.append(KEYPOINT_JOINT[k])
        stack.extend(reversed(children[k]))
    motion = np.concatenate([root_pos, root_euler, ang[:, order].reshape(len(q), -1)], 1)
    lines += ["MOTION", f"Frames: {len(q)}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in motion]
    outputs.write_text(path, "\n".join(lines) + "\n")
    return path


def plot(path: Path, kp_obs: np.ndarray, kp_ref: np.ndarray, fps: float, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(kp_ref)) / fps
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for kp, lab, style in ((kp_obs, "input", "--"), (kp_ref, "refined", "-")):
        axes[0].plot(kp[:, 0, 0], kp[:, 0, 1], style, label=lab)
        axes[1].plot(t, kp[:, 0, 2], style, label=lab)
        axes[2].plot(t, kp[:, FOOT_POINTS, 2].min(-1), style, label=lab)
    axes[0].set(title="root path (top view) [m]", xlabel="x", ylabel="y", aspect="equal")
    axes[1].set(title="root height [m]", xlabel="time [s]")
    axes[2].set(title="lowest foot point [m]", xlabel="time [s]")
    axes[2].axhline(0.0, color="k", lw=0.8)
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    outputs.save_figure(fig, path, dpi=100)
    plt.close(fig)
    return path


GROUND_MODES = ("refined", "physics")


#: the files refine writes beside each other: OUTPUT.npz, OUTPUT.bvh, OUTPUT.png
OUTPUT_SUFFIXES = (".npz", ".bvh", ".png")
#: the input frame rates (Hz) refine accepts (``--fps``): below, one frame would become thousands at the row's
#: rate; above, not a motion recording
FPS_RANGE = (1.0, 1000.0)
#: metres per unit of ``--units``
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: a body's per-frame joint extent (metres) outside this range is not a person in metres
BODY_EXTENT_M = (0.3, 3.0)


def check_options(fps: float, up_axis: str, ground: str, units: str, output: str | Path,
                  passes: int = two_pass.DEFAULT_PASSES, input_path: str | Path = "refined") -> Path:
    """Refuse bad options before anything is read or computed (one line each, naming the option); returns the
    output stem (``outputs.output_stem``: a folder ``-o`` gets the input's name inside it)."""
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps: {fps!r} is not a frame rate; expected a number > 0 (Hz), e.g. --fps 30")
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise ValueError(f"--fps: {fps:g} Hz is outside the frame rates of motion recordings; expected a number in "
                         f"[{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}] (Hz), e.g. --fps 30")
    up_rotation(up_axis, "--up-axis")
    if ground not in GROUND_MODES:
        raise ValueError(f"--ground must be one of {', '.join(GROUND_MODES)}, got {ground!r}")
    if units not in UNITS:
        raise ValueError(f"--units must be one of {', '.join(UNITS)}, got {units!r}")
    if passes not in two_pass.PASSES:
        raise ValueError(f"--passes must be one of {', '.join(map(str, two_pass.PASSES))}, got {passes!r}")
    base = outputs.output_stem(output, OUTPUT_SUFFIXES, Path(input_path).stem)
    outputs.require_writable(base.parent if str(base.parent) else Path("."))
    for suffix in OUTPUT_SUFFIXES:  # before any work: a result that cannot be written is not computed
        target = outputs.with_extension(base, suffix)
        if target.is_dir():
            raise outputs.OutputError(f"{target}: a folder stands where refine writes its output; move it or "
                                      "choose another -o")
        if target.exists() and not target.is_symlink() and not os.access(target, os.W_OK):
            raise outputs.OutputError(f"{target}: cannot be replaced (read-only or immutable); make it writable or "
                                      "choose another -o")
        if target.resolve() == Path(input_path).resolve():
            raise outputs.OutputError(f"-o {output}: refine would write over its input {input_path}; choose another "
                                      "-o")
    return base


#: frames per IK fit: a longer input is fitted in chunks of this many (bounded memory), its bones first, on
#: this many frames spread over the whole recording
IK_CHUNK = 2000


def fit_long(target: np.ndarray, ids: list[int], iters: int, chunk: int | None = None, feet=None
             ) -> tuple[np.ndarray, np.ndarray, float]:
    """IK of joints (T, K, 3) of any length in bounded memory: up to ``chunk`` frames at once (default
    :data:`IK_CHUNK`). Longer inputs get their bones from ``chunk`` frames spread evenly over the whole
    recording, then their poses chunk by chunk with those bones held (a progress bar on stderr). ``feet``: the
    fit's foot terms (``ik.FeetTerms``, per frame: cut with the chunks). Returns (q (T, 67), bone log scales
    (26,), mean residual in metres)."""
    from dataclasses import replace

    from tqdm.auto import tqdm

    from osdbench.data.ik import fit_clip

    chunk = IK_CHUNK if chunk is None else int(chunk)
    def feet_of(rows):
        return None if feet is None else replace(feet, stance=feet.stance[rows])

    if len(target) <= chunk:
        q, _kp, log_scale, resid = fit_clip(target, ids, iters=iters, feet=feet)
        return q, log_scale, resid
    sample = np.linspace(0, len(target) - 1, chunk).round().astype(int)
    # the bones from frames far apart; only the bones are kept, and the foot terms' stage moves no bone (only
    # the ankles' and feet's pitch): it is not run
    _q, _kp, log_scale, _r = fit_clip(target[sample], ids, iters=iters, feet=None)
    parts, resids = [], []
    starts = range(0, len(target), chunk)
    for lo in tqdm(starts, desc="IK", unit="chunk", leave=False):
        q, _kp, _ls, r = fit_clip(target[lo:lo + chunk], ids, iters=iters, log_scale=log_scale,
                                  feet=feet_of(slice(lo, lo + chunk)))
        parts.append(q)
        resids.append(r * len(q))
    return np.concatenate(parts), log_scale, float(sum(resids) / len(target))


def in_metres(arr: np.ndarray, kind: str, units: str, path, check_up: bool = False) -> np.ndarray:
    """Positions to metres by ``--units``; joints whose body extent does not look like a person in metres
    are refused with the likely unit (``--units`` to say it). (A BVH's unit is found from its thighs.)"""
    arr = arr.copy()
    if kind == "states":
        arr[:, state.ROOT_POS] *= UNITS[units]
        return arr
    if kind not in JOINT_FORMATS:
        return arr
    arr *= UNITS[units]
    extent = float(np.median(np.ptp(arr, axis=1).max(-1)))
    lo, hi = BODY_EXTENT_M
    if not lo <= extent <= hi:
        guess = next((u for u, f in UNITS.items() if lo <= extent / UNITS[units] * f <= hi), None)
        hint = f"; they look like {guess}: pass --units {guess}" if guess and guess != units else ""
        raise DataError(f"{path}: the joints span {extent:.3g} m per frame in --units {units}, not a body "
                        f"({lo:g}-{hi:g} m){hint}")
    if check_up:
        _check_upright(arr, path)
    return arr


#: a body whose median height (its joints' extent along z) is below this share of its longest horizontal extent
#: lies along the floor: most likely joints given in a y-up frame without --up-axis
UPRIGHT_SHARE = 0.5


def _check_upright(joints: np.ndarray, path) -> None:
    """Refuse joints (T, J, 3) that lie along the floor in every frame when no ``--up-axis`` was given."""
    extent = np.median(np.ptp(joints, axis=1), axis=0)  # (3,) metres: x, y, z
    if extent[2] < UPRIGHT_SHARE * extent[:2].max():
        axis = "xy"[int(np.argmax(extent[:2]))]
        raise DataError(f"{path}: the body is {extent[2]:.2f} m tall and {extent[:2].max():.2f} m long along {axis} "
                        f"with z up: its up axis looks like {axis}; pass --up-axis {axis} (or -{axis}, e.g. an image "
                        "camera frame), or --up-axis z if the person really lies down")


def plausible_frames(q: np.ndarray, valid, plausibility, path) -> tuple[np.ndarray, np.ndarray | None]:
    """Frames outside the state's physical ranges (``plausibility``) become missing: their state holds the
    last plausible one and ``valid`` is 0 there (a warning says how many)."""
    from osdbench.data.schema import held_source

    ok = plausibility(torch.from_numpy(q)).numpy()
    if ok.all():
        return q, valid
    if not ok.any():
        raise DataError(f"{path}: no frame is a plausible state (root within {plausibility.root_radius:g} m, joint "
                        f"angles within {plausibility.max_angle:g} rad, unit root quaternion); check --units and "
                        "the input's layout")
    print(f"warning: {int((~ok).sum())} of {len(ok)} frames are outside the physical ranges (first: frame "
          f"{int(np.flatnonzero(~ok)[0])}); they are treated as missing", flush=True)
    valid = ok.astype(np.float64) if valid is None else np.asarray(valid) * ok
    return q[held_source(ok)], valid


def _frame_bar(frames: int, passes: int = 1):
    """A progress bar over the loop's steps, ``passes`` over ``frames`` (stderr; hidden for short inputs)."""
    from tqdm.auto import tqdm

    return tqdm(total=passes * (frames - 1), desc="refine", unit="frame", leave=False, disable=frames < 2000)


def load_row(model: str | Path) -> tuple[torch.nn.Module, object, str]:
    """(system, resolved config, label) of ``model``: a run folder (``config.yaml`` + checkpoints, read by
    ``load_system``), else a shipped model's name or a model folder (``osdbench.method.pretrained``)."""
    from osdbench.method import pretrained

    path = Path(model)
    if (path / "config.yaml").exists() and not (path / pretrained.CARD).exists():
        from osdbench.training.runner import load_system, run_config  # (Lightning: ~3 s of imports, runs only)

        return load_system(path), run_config(path), str(path)
    loaded = pretrained.load_pretrained(model)
    if loaded.card.get("known_issue"):  # what the model card says a user must know (docs/models.md)
        print(f"note: model {loaded.card.get('name', path.name)}: {loaded.card['known_issue']}", flush=True)
    return loaded.system, loaded.config, f"model {loaded.card.get('name', path.name)}"


@dataclass
class Fitted:
    """refine's input as states at the row's rate: ``q`` (T, 67), ``valid`` (T,) or None, the person's bone
    log scales ``log_scale`` (26,) (joints input) or None (the average proxy), the input's ``kind``."""

    q: np.ndarray
    valid: np.ndarray | None
    log_scale: np.ndarray | None
    kind: str


def fit_input(input_path: str | Path, fps: float, rate: float, plausibility, up_axis: str | None = "z",
              units: str = "m", fmt: str = "auto") -> Fitted:
    """Read an input (:func:`read_input`, :func:`in_metres`) and bring it to states at ``rate`` Hz: joints are
    resampled first (linearly, from ``fps``), then fitted by the IK at the row's rate (:func:`to_states`: half
    the frames of a 50 Hz input); states are resampled as states (slerp for the root). Frames outside the
    physical ranges become missing (:func:`plausible_frames`). ``up_axis`` None: z, and joints that lie along
    the floor in every frame are refused (the axis not given, not said)."""
    seq = read_input(input_path, up_axis or "z", fmt)
    seq.values = in_metres(seq.values, seq.kind, units, input_path, check_up=up_axis is None)
    _check_length(int(len(seq.values) * float(rate) / float(fps)), input_path, fps, rate)  # before allocating
    if seq.joints:
        seq.values = _resampled_points(seq.values, float(fps), float(rate))
        _check_length(len(seq.values), input_path, fps, rate)
        q, log_scale = to_states(seq, rate)
        q, valid = plausible_frames(q, None, plausibility, input_path)
    else:
        q, log_scale = seq.values, None
        q, valid = plausible_frames(q, seq.valid, plausibility, input_path)
        q, valid = _resampled(q, valid, float(fps), float(rate))
    _check_length(len(q), input_path, fps, rate)
    return Fitted(q, valid, log_scale, seq.kind)


#: the most frames refine takes at the row's rate (11 hours at 25 Hz): a longer input is cut before it is read whole
MAX_FRAMES = 1_000_000


def _check_length(frames: int, input_path, fps: float, rate: float) -> None:
    if frames > MAX_FRAMES:
        raise DataError(f"{input_path}: {frames} frames at {rate:g} Hz from {fps:g} Hz; refine takes at most "
                        f"{MAX_FRAMES} (is --fps right? else cut the recording into parts)")
    if frames < MIN_FRAMES:
        raise DataError(f"{input_path}: {frames} frames at {rate:g} Hz after resampling from {fps:g} Hz; "
                        f"refine needs at least {MIN_FRAMES} (is --fps right?)")


def _resampled_points(points: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Joints (T, J, 3) at ``fps_in`` -> at ``fps_out`` over the same span (linear interpolation)."""
    from osdbench.data.windows import interp_rows

    if abs(fps_in - fps_out) < 1e-9:
        return points
    t = np.arange(len(points)) / fps_in
    t_out = np.arange(int(np.floor(t[-1] * fps_out + 1e-9)) + 1) / fps_out
    return interp_rows(t_out, t, points)


def refine(model: str | Path, input_path: str | Path, output: str | Path, fps: float = 25.0,
           up_axis: str | None = "z", ground: str = "refined", units: str = "m", fmt: str = "auto",
           fitted: Fitted | None = None, passes: int = two_pass.DEFAULT_PASSES, feet: str = "planted") -> dict:
    """Refine one sequence with ``model`` (``default``, another shipped model, a model folder or a run folder:
    :func:`load_row`); returns the written paths and a summary. See the module docstring.

    ``ground``: ``refined`` (default) puts the refined motion on the input's floor: its lowest foot point
    where the grounded input's is, the median over frames (:func:`osdbench.data.contacts.foot_height_offset`;
    a row trained elsewhere may carry a constant height offset, e.g. feet ~5 cm up on CMU clips; the 5th
    percentile of the refined feet, used before, moved by the depth of a few frames' dip through the floor:
    15 cm on a CMU walk); ``physics`` keeps the heights the loop produced.
    ``units``: the input's length unit (m, cm, mm); ``fmt``: the input's layout (``FORMATS``; auto: by shape).
    ``fitted``: the input already brought to the row's rate (:func:`fit_input`), to refine one input with
    several rows without fitting it again. ``passes``: 2 (default) runs the row forward and backward over the
    recording and meets the two halfway (:mod:`osdbench.method.two_pass`); 1 the forward pass alone.
    ``feet``: ``planted`` (default) pins every stance foot of the refined motion where it landed, on the floor,
    and smooths the rest (:func:`osdbench.data.foot_cleanup.plant_refined`); ``loop`` keeps the loop's output.
    The summary's ``plausibility`` holds :func:`osdbench.data.foot_cleanup.plausibility_of` the input and the
    output."""
    started = time.perf_counter()
    stem = check_options(fps, up_axis or "z", ground, units, output, passes, input_path)
    if fmt not in FORMATS:
        raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if feet not in FEET_MODES:
        raise ValueError(f"--feet must be one of {', '.join(FEET_MODES)}, got {feet!r}")
    from osdbench.plumbing.config import root_section

    system, cfg, label = load_row(model)  # one line when it is not a model, its files are damaged or do not fit
    rate = float(cfg.dataset.fps)
    plausibility = state.Plausibility.from_config(cfg.plausibility if "plausibility" in cfg
                                                  else root_section("plausibility"))
    if fitted is None:
        fitted = fit_input(input_path, fps, rate, plausibility, up_axis, units, fmt)
    obs, valid, log_scale, kind = fitted.q, fitted.valid, fitted.log_scale, fitted.kind
    # the person's bones (the IK's fit of joints input) through the loop and into the outputs
    subject = None if log_scale is None else torch.as_tensor(log_scale, dtype=torch.float32)[None]
    # on the ground and aligned at frame 0, as the benchmark's recordings; the input's feet are those of its
    # own skeleton (the IK's bones, or the average one), not the row's learned bones (which would move the
    # input's ground)
    fk_input = ForwardKinematics()
    with torch.no_grad():
        floor = ground_height(fk_input(torch.from_numpy(obs).float()[None], subject=subject)[0].numpy())
    shift = np.r_[obs[0, state.ROOT_POS][:2], floor]
    obs = obs.copy()
    obs[:, state.ROOT_POS] -= shift
    with torch.no_grad(), _frame_bar(len(obs), passes) as bar:
        vt = None if valid is None else torch.from_numpy(valid).float()[None]
        q_ref, rho = two_pass.rollout_with_contacts(system, torch.from_numpy(obs).float()[None], vt, subject,
                                                    passes, on_frame=bar.update)
        q_ref = q_ref[0].double()
        kp_ref = system.keypoints(q_ref.float()[None], subject)[0].double().numpy()
        kp_obs = fk_input(torch.from_numpy(obs).float()[None], subject=subject)[0].double().numpy()
        bones = system.fk.offsets_for(system.subject_bones(subject)).detach().double().numpy().reshape(-1, 26, 3)[0]
    # back to the input's horizontal placement; heights on the ground z = 0 (the physics' plane)
    back = np.r_[shift[:2], 0.0]
    lift = np.r_[0.0, 0.0, -foot_height_offset(kp_ref, kp_obs) if ground == "refined" else 0.0]
    q_ref = q_ref.numpy().copy()
    q_ref[:, state.ROOT_POS] += back + lift
    obs[:, state.ROOT_POS] += back
    kp_ref += back + lift
    kp_obs += back
    if feet == "planted":
        q_ref, kp_ref = foot_cleanup.plant_refined(q_ref, bones)
    before, after = (foot_cleanup.plausibility_of(kp) for kp in (kp_obs, kp_ref))
    base = stem
    npz = outputs.save_npz(outputs.with_extension(base, ".npz"), q=q_ref, keypoints=kp_ref, observation=obs,
                           input_keypoints=kp_obs, fps=rate, bone_offsets=bones,
                           **({} if rho is None else {"contact_probability": rho[0].double().numpy()}),
                           plausibility_keys=np.array(list(before)), plausibility_input=np.array(list(before.values())),
                           plausibility_output=np.array(list(after.values())))
    bvh = write_bvh(outputs.with_extension(base, ".bvh"), q_ref, bones, rate)
    png = plot(outputs.with_extension(base, ".png"), kp_obs, kp_ref, rate, f"{Path(input_path).name} refined by "
               f"{cfg.filter.name} + {cfg.dynamics.name} ({label})")
    seconds = time.perf_counter() - started
    return {"npz": npz, "bvh": bvh, "png": png, "frames": len(q_ref), "fps": rate, "input": kind, "model": label,
            "height_shift_m": float(lift[2]), "seconds": seconds, "passes": passes, "feet": feet,
            "plausibility": {"input": before, "output": after}}


#: what ``--feet`` accepts (:func:`refine`)
FEET_MODES = ("planted", "loop")



def plausibility_table(p: dict) -> str:
    """The input's and the output's plausibility (``refine``'s summary) side by side, one line each."""
    names = {"stance_slide_mm": "stance slide mm/frame", "penetration_mm": "penetration mm",
             "stance_float_mm": "stance float mm", "jitter_mm": "jitter mm/frame^2", "bone_spread_mm": "bone spread mm"}
    width = max(map(len, names.values()))
    lines = [f"{'plausibility':<{width}}  {'input':>8}  {'output':>8}"]
    lines += [f"{names[k]:<{width}}  {p['input'][k]:>8.1f}  {p['output'][k]:>8.1f}" for k in p["input"]]
    return "\n".join(lines)


def main(model: str, input_path: str, output: str, fps: float, up_axis: str | None, ground: str = "refined",
         units: str = "m", view: bool = False, fmt: str = "auto", passes: int | None = None,
         feet: str = "planted") -> int:
    passes = two_pass.DEFAULT_PASSES if passes is None else passes
    res = refine(model, input_path, output, fps, up_axis, ground, units, fmt, passes=passes, feet=feet)
    if view:
        from osdbench.jobs.view import view as write_view

        res.update(write_view(res["npz"]))
    views = "".join(f", {res[k]}" for k in ("gif", "html") if k in res)
    print(plausibility_table(res["plausibility"]))
    print(f"refined {res['frames']} frames ({res['input']} input, {res['fps']:g} Hz; {res['model']}; "
          f"{'forward and backward' if res['passes'] == 2 else 'forward'}; feet {res['feet']}) in "
          f"{res['seconds']:.1f} s "
          f"({res['frames'] / max(res['seconds'], 1e-9):.0f} frames/s): wrote {res['npz']}, {res['bvh']}, "
          f"{res['png']}{views}")
    return 0
