"""Motion capture readers (``osdbench/data/mocap_files.py``) on BVH files the tests write from the BVH
definition: rig by joint names, units, up axis, handedness and T-pose frames found from the file."""

from pathlib import Path

import numpy as np
import pytest

from osdbench.data import mocap_files as mf
from osdbench.data.conventions import OURS
from osdbench.data.schema import DataError

#: a Daz-named rig (Hahne's Daz release): name -> (parent, offset in cm); Y up, facing +Z, left = +X
DAZ = {
    "hip": (None, (0, 90, 0)), "abdomen": ("hip", (0, 10, 0)), "chest": ("abdomen", (0, 12, 0)),
    "neck": ("chest", (0, 24, 0)), "head": ("neck", (0, 8, 0)),
    "lShldr": ("chest", (15, 20, 0)), "lForeArm": ("lShldr", (0, -28, 0)), "lHand": ("lForeArm", (0, -25, 0)),
    "rShldr": ("chest", (-15, 20, 0)), "rForeArm": ("rShldr", (0, -28, 0)), "rHand": ("rForeArm", (0, -25, 0)),
    "lThigh": ("hip", (9, -5, 0)), "lShin": ("lThigh", (0, -42, 0)), "lFoot": ("lShin", (0, -40, 0)),
    "rThigh": ("hip", (-9, -5, 0)), "rShin": ("rThigh", (0, -42, 0)), "rFoot": ("rShin", (0, -40, 0)),
}


def write_bvh(path: Path, rig: dict, frames: list[dict[str, tuple]], scale: float = 1.0, fps: float = 60.0):
    """A BVH file (HIERARCHY + MOTION). ``frames``: per frame, joint -> (Z, X, Y) degrees (missing: 0);
    the root's 6 channels are its offset as position, then its rotation."""
    children: dict = {}
    for name, (parent, _) in rig.items():
        children.setdefault(parent, []).append(name)
    lines, order = ["HIERARCHY"], []

    def emit(name, depth):
        pad = "  " * depth
        parent, off = rig[name]
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {' '.join(str(v * scale) for v in (off if parent else (0, 0, 0)))}")
        chans = "6 Xposition Yposition Zposition" if parent is None else "3"
        lines.append(f"{pad}  CHANNELS {chans} Zrotation Xrotation Yrotation")
        order.append(name)
        kids = children.get(name, [])
        for kid in kids:
            emit(kid, depth + 1)
        if not kids:
            lines.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 {5 * scale} 0", pad + "  }"])
        lines.append(pad + "}")

    emit(children[None][0], 0)
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {1 / fps:.6f}"]
    root_pos = [v * scale for v in rig[order[0]][1]]
    for f in frames:
        vals = list(root_pos)
        for name in order:
            vals += list(f.get(name, (0, 0, 0)))
        lines.append(" ".join(f"{v:.4f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")
    return path


def _walk_frames(n=4):
    """Knees bent forward (a positive X rotation of the shin swings the ankle to -Z, behind a body facing +Z)."""
    return [{"lShin": (0, 20 + 5 * i, 0), "rShin": (0, 10, 0)} for i in range(n)]


def _tpose():
    return {"lShldr": (90, 0, 0), "rShldr": (-90, 0, 0)}  # arms rotated up to horizontal, out to the sides


def test_daz_rig_units_up_axis_and_tpose_found_from_the_file(tmp_path):
    path = write_bvh(tmp_path / "daz.bvh", DAZ, [_tpose()] + _walk_frames())
    clip = mf.read_bvh(path)
    assert (clip.rig, clip.units, clip.up, clip.lead_frames) == ("daz", "cm", "y", 1)
    assert clip.points.shape == (4, 15, 3) and clip.forward_check > 0.9
    col = {k: i for i, k in enumerate(clip.ids)}
    p = clip.points[0]
    assert p[col[OURS["root"]], 2] == pytest.approx(0.90)           # Y up, cm -> z up, metres
    assert p[col[OURS["neck"]], 2] == pytest.approx(0.90 + 0.46)    # abdomen + chest + neck
    assert p[col[OURS["l_hip"]]] == pytest.approx([0.09, 0, 0.85])  # BVH +X (the left) stays +x
    # (x, y, z)_bvh -> (x, -z, y): the bent left knee's ankle swings behind, to -Z in BVH = +y here
    assert p[col[OURS["l_ankle"]], 1] > 0.1


@pytest.mark.parametrize("scale, units", [(0.01, "m"), (1 / 2.54, "inch"), (1.0, "cm")])
def test_units_detected_by_the_thigh_length(tmp_path, scale, units):
    clip = mf.read_bvh(write_bvh(tmp_path / "u.bvh", DAZ, _walk_frames(), scale=scale))
    assert clip.units == units
    assert clip.points[0, clip.ids.index(OURS["root"]), 2] == pytest.approx(0.90, rel=0.02)


def test_units_no_human_fits_is_one_clear_line(tmp_path):
    path = write_bvh(tmp_path / "dm.bvh", DAZ, _walk_frames(), scale=0.1)  # decimetres: thigh 4.2 units
    with pytest.raises(DataError, match=r"dm\.bvh: field 'OFFSET': median thigh length 4\.2 file units"):
        mf.read_bvh(path)


def test_mirrored_rig_is_refused(tmp_path):
    """Left and right names exchanged (the plausible bug of a joint map): the knees then bend backwards."""
    swap = {"l": "r", "r": "l"}

    def rename(n):
        return swap[n[0]] + n[1:] if n[0] in "lr" and n[1].isupper() else n

    mirrored = {rename(name): (rename(parent) if parent else None, off) for name, (parent, off) in DAZ.items()}
    frames = [{swap[k[0]] + k[1:]: v for k, v in f.items()} for f in _walk_frames()]
    with pytest.raises(DataError, match="left and right joints look exchanged"):
        mf.read_bvh(write_bvh(tmp_path / "m.bvh", mirrored, frames))


def test_z_up_file_is_turned_to_ours(tmp_path):
    """The same rig with Z up (offsets (x, y, z) -> (x, -z, y)): the same points come out."""
    zup = {n: (p, (o[0], -o[2], o[1])) for n, (p, o) in DAZ.items()}
    # a rotation about X is the same rotation in both frames (X is shared), so the same frames serve
    a = mf.read_bvh(write_bvh(tmp_path / "y.bvh", DAZ, _walk_frames()))
    b = mf.read_bvh(write_bvh(tmp_path / "z.bvh", zup, _walk_frames()))
    assert (a.up, b.up) == ("y", "z")
    assert np.allclose(a.points, b.points, atol=1e-4)


def test_unknown_rig_names_the_table(tmp_path):
    rig = {("x" + k): (("x" + p) if p else None, o) for k, (p, o) in DAZ.items()}
    with pytest.raises(DataError, match="OURS_FOR_CMU_RIG"):
        mf.read_bvh(write_bvh(tmp_path / "x.bvh", rig, _walk_frames()))


def test_raised_arms_without_a_jump_are_not_a_tpose(tmp_path):
    """A dancer holding the arms out from the first frame on keeps those frames (no jump to another pose)."""
    clip = mf.read_bvh(write_bvh(tmp_path / "arms.bvh", DAZ, [dict(_tpose(), **f) for f in _walk_frames()]))
    assert clip.lead_frames == 0 and len(clip.points) == 4


def _manifest_entry(file: str, subject: str, kind: str = "dance") -> dict:
    return {"file": file, "rig": "daz", "fps": 60.0, "fps_header": 60.0, "subject": subject, "kind": kind,
            "cmu": f"fixture {file}", "trial": None, "description": "", "repo": "tests", "path": file,
            "commit": "0" * 40, "repo_license": "MIT", "license": "CMU mocap terms", "lead_frames": 0}


def test_retarget_end_to_end_and_refit_only_one_clip(tmp_path):
    """Two written clips through rig detection, IK and the report; ``only`` refits one and keeps the other."""
    import json

    from osdbench.data import cmu
    from osdbench.plumbing.config import compose

    frames = [{"lShin": (0, 20 + 10 * np.sin(i / 5), 0), "rShin": (0, 20 - 10 * np.sin(i / 5), 0)}
              for i in range(40)]
    write_bvh(tmp_path / "a.bvh", DAZ, frames)
    write_bvh(tmp_path / "b.bvh", DAZ, frames)
    (tmp_path / "manifest.json").write_text(json.dumps([_manifest_entry("a.bvh", "1"), _manifest_entry("b.bvh", "2")]))
    d = compose(["dataset=cmu", "dataset.ik_iters=30"]).dataset
    asset = tmp_path / "out" / "asset.npz"
    asset.parent.mkdir()
    rows = cmu.retarget(tmp_path, asset, d)
    assert [r["status"] for r in rows] == ["kept", "kept"] and rows[0]["residual_mm"] < 30
    a, b = (r["name"] for r in rows)
    first = {s.meta["name"]: s.q for s in cmu.load_asset(asset)}
    # b changes (longer shins), a must stay bit for bit
    write_bvh(tmp_path / "b.bvh", {**DAZ, "lFoot": ("lShin", (0, -45, 0)), "rFoot": ("rShin", (0, -45, 0))}, frames)
    again = cmu.retarget(tmp_path, asset, d, only=["b.bvh"])
    second = {s.meta["name"]: s.q for s in cmu.load_asset(asset)}
    assert len(again) == 2 and np.array_equal(first[a], second[a]) and not np.array_equal(first[b], second[b])
    with pytest.raises(DataError, match="--only: c.bvh not in"):
        cmu.retarget(tmp_path, asset, d, only=["c.bvh"])


def test_a_leading_frame_facing_elsewhere_is_dropped(tmp_path):
    """acRNN's Indian-dance clips open with a reference frame whose root rotation is zeroed (87-180 degrees from
    the first captured frame): that frame is not motion. A heading turned by 180 degrees about the up axis
    (Y in this file) before the walk frames is dropped; the walk's own heading is kept."""
    walk = [dict(f, hip=(0, 0, 180)) for f in _walk_frames()]  # the capture faces -Z
    clip = mf.read_bvh(write_bvh(tmp_path / "ref.bvh", DAZ, [_walk_frames(1)[0]] + walk))
    assert clip.lead_frames == 1 and len(clip.points) == 4
    col = clip.ids.index(OURS["l_hip"])
    assert clip.points[0, col, 0] == pytest.approx(-0.09)  # the kept first frame faces the capture's way


def test_a_steady_turn_is_kept(tmp_path):
    """A body turning 30 degrees a frame (under the 45-degree rule) keeps every frame."""
    frames = [dict(f, hip=(0, 0, 30 * i)) for i, f in enumerate(_walk_frames(5))]
    clip = mf.read_bvh(write_bvh(tmp_path / "turn.bvh", DAZ, frames))
    assert clip.lead_frames == 0 and len(clip.points) == 5
