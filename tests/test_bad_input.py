"""The fourth bad-input round: files that carry code, outputs that would land somewhere else or over something,
config lines that mean nothing, BVH files that hang a parser, and the one-line messages of what no command
caught. Every refusal is checked for its line (file, field, fix) and, where the input carried code, for the
absence of what the code would have done."""

import io
import json
import pickle
import sqlite3
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from osdbench.data.schema import DataError
from osdbench.plumbing import outputs
from osdbench.plumbing.config import ConfigError, compose


# ---------------------------------------------------------------------------------------------
# files that carry code
# ---------------------------------------------------------------------------------------------
class Payload:
    """Unpickling this writes ``marker``: what a hostile file would do, made visible."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))  # io.open: creating the file is the visible effect


def _object_npy(payload) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.array([payload, 1.0], dtype=object), allow_pickle=True)
    return buf.getvalue()


def test_the_payload_runs_when_numpy_is_told_to_trust_it(tmp_path):
    """The oracle: the file really carries code (plain ``np.load(allow_pickle=True)`` runs it)."""
    marker = tmp_path / "ran"
    path = tmp_path / "walk.npy"
    path.write_bytes(_object_npy(Payload(marker)))
    np.load(path, allow_pickle=True)
    assert marker.exists()


def test_refine_refuses_a_pickle_payload_in_npy_npz_and_trace(tmp_path):
    from osdbench.jobs.refine import read_input
    from osdbench.plumbing.safe_files import UnsafeFileError

    marker = tmp_path / "ran"
    npy = tmp_path / "walk.npy"
    npy.write_bytes(_object_npy(Payload(marker)))
    npz = tmp_path / "walk.npz"
    with zipfile.ZipFile(npz, "w") as z:
        z.writestr("joints3d.npy", _object_npy(Payload(marker)))
    trace = tmp_path / "trace.npz"  # TRACE's results: a pickled dict under 'outputs'
    with zipfile.ZipFile(trace, "w") as z:
        z.writestr("outputs.npy", _object_npy({"smpl_thetas": Payload(marker)}))
    for path, field in ((npy, "array"), (npz, "joints3d"), (trace, "outputs")):
        with pytest.raises(DataError, match=rf"{path.name}: field '{field}': holds a pickled .*does not load"):
            read_input(path, "z")
        assert not marker.exists(), path
    assert UnsafeFileError.__mro__[1] is ValueError


def test_plain_object_arrays_still_read(tmp_path):
    """What the formats really hold (arrays in a pickled dict) passes the allow list, numpy 1 or 2."""
    from osdbench.plumbing.safe_files import load_numpy

    path = tmp_path / "trace.npz"
    inner = {"a": np.arange(6.0).reshape(2, 3), "n": np.int64(3), "names": ["x", "y"], "t": (1, 2.5)}
    np.savez(path, outputs=np.array(inner, dtype=object), plain=np.ones(3))
    got = load_numpy(path)
    out = got["outputs"].item()
    assert np.array_equal(out["a"], inner["a"]) and out["n"] == 3 and out["names"] == ["x", "y"]
    assert np.array_equal(got["plain"], np.ones(3))


def test_trace_frame_index_bounded_before_allocation(tmp_path):
    from osdbench.data.trace import MAX_VIDEO_FRAMES, video_frames

    path = tmp_path / "v.mp4.npz"
    outputs_ = {"cam_trans": np.zeros((2, 3)), "smpl_thetas": np.zeros((2, 72)),
                "reorganize_idx": np.array([0, 10 ** 9]), "track_ids": np.zeros(2, int)}
    np.savez(path, outputs=np.array(outputs_, dtype=object))
    with pytest.raises(DataError, match=rf"field 'outputs.reorganize_idx': a frame index of {10 ** 9}; .*"
                                        rf"{MAX_VIDEO_FRAMES}"):
        video_frames(path)


def test_sportspose_calibration_pickle_payload_refused(tmp_path):
    from osdbench.plumbing.safe_files import UnsafeFileError, load_pickle

    marker = tmp_path / "ran"
    path = tmp_path / "calib.pkl"
    path.write_bytes(pickle.dumps({"K": np.eye(3), "hook": Payload(marker)}))
    with pytest.raises(UnsafeFileError, match=r"calib.pkl: holds a pickled io.open"):
        load_pickle(path)
    assert not marker.exists()
    path.write_bytes(pickle.dumps({"K": np.eye(3), "dist": np.zeros(5)}))
    assert np.array_equal(load_pickle(path)["K"], np.eye(3))


def test_checkpoint_payload_refused_without_running(tmp_path):
    from osdbench.training.runner import CheckpointError, read_checkpoint

    marker = tmp_path / "ran"
    path = tmp_path / "last.ckpt"
    torch.save({"state_dict": {"w": torch.ones(2)}, "hook": Payload(marker)}, path)
    with pytest.raises(CheckpointError, match="last.ckpt: holds a pickled io.open, which osdbench does not load"):
        read_checkpoint(path)
    assert not marker.exists()
    torch.save({"state_dict": {"w": torch.ones(2)}, "epoch": 3}, path)
    assert torch.equal(read_checkpoint(path)["w"], torch.ones(2))


def test_run_config_yaml_python_tag_refused(tmp_path):
    from osdbench.training.runner import CheckpointError, run_config

    marker = tmp_path / "ran"
    (tmp_path / "config.yaml").write_text(f"seed: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(CheckpointError, match="config.yaml"):
        run_config(tmp_path)
    assert not marker.exists()


# ---------------------------------------------------------------------------------------------
# where an output lands
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("given, expected", [
    ("out/walk.v2", "out/walk.v2"),        # a dot in the name stays: not out/walk.npz
    ("out/walk.npz", "out/walk"),          # the command's own suffix is dropped
    ("out/walk.bvh", "out/walk"),
    ("results/", "results/clip"),          # a folder gets the input's name inside it
])
def test_output_stem(given, expected):
    assert outputs.output_stem(given, (".npz", ".bvh", ".png"), "clip") == Path(expected)
    assert outputs.with_extension(Path(expected), ".npz") == Path(expected + ".npz")


def test_output_stem_existing_folder_and_empty(tmp_path):
    assert outputs.output_stem(tmp_path, (".npz",), "clip") == tmp_path / "clip"
    assert outputs.output_stem(".", (".npz",), "clip") == Path("clip")  # the working folder is a folder
    for bad in ("", "  ", str(tmp_path / "nowhere" / "..")):
        with pytest.raises(outputs.OutputError, match="-o"):
            outputs.output_stem(bad, (".npz",), "clip")


def test_save_npz_replaces_a_symlink_not_its_target(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep")
    link = tmp_path / "out.npz"
    link.symlink_to(target)
    outputs.save_npz(link, a=np.ones(2))
    assert target.read_text() == "keep"
    assert not link.is_symlink() and np.array_equal(np.load(link)["a"], np.ones(2))
    assert [p.name for p in tmp_path.iterdir() if ".tmp" in p.name] == []


def test_atomic_write_into_a_folder_names_it(tmp_path):
    (tmp_path / "out.csv").mkdir()
    with pytest.raises(outputs.OutputError, match=r"out.csv: a folder stands there"):
        outputs.write_text(tmp_path / "out.csv", "x")


def test_refine_options_refuse_writing_over_the_input(tmp_path):
    from osdbench.jobs.refine import check_options

    inp = tmp_path / "walk.npz"
    inp.write_bytes(b"")
    with pytest.raises(outputs.OutputError, match="write over its input"):
        check_options(25.0, "z", "refined", "m", tmp_path / "walk", input_path=inp)
    assert check_options(25.0, "z", "refined", "m", f"{tmp_path}/res/", input_path=inp) == tmp_path / "res" / "walk"
    for fps in (1e-6, 0.0, -25.0, float("nan"), 1e9):
        with pytest.raises(ValueError, match="--fps"):
            check_options(fps, "z", "refined", "m", tmp_path / "o", input_path=inp)


def test_refine_refuses_complex_and_lying_bodies(tmp_path):
    from osdbench.jobs.refine import in_metres, read_input

    path = tmp_path / "c.npy"
    np.save(path, np.ones((20, 17, 3), dtype=complex))
    with pytest.raises(DataError, match=r"c.npy: field 'array': holds complex numbers"):
        read_input(path, "z")
    rng = np.random.default_rng(0)
    body = rng.normal(size=(30, 17, 3)) * [0.2, 0.2, 0.6]  # tall along z: upright
    in_metres(body, "h36m17", "m", path, check_up=True)
    with pytest.raises(DataError, match=r"up axis looks like y; pass --up-axis y"):
        in_metres(body[..., [0, 2, 1]], "h36m17", "m", path, check_up=True)


# ---------------------------------------------------------------------------------------------
# model folders, cards, tables
# ---------------------------------------------------------------------------------------------
def test_model_export_target(tmp_path):
    from osdbench.jobs.model_export import BACKUPS, backup_model, export_target
    from osdbench.method import pretrained

    for bad in ("../../x", "a/b", "..", "", "-rf"):
        with pytest.raises(ValueError, match="one folder name"):
            export_target(bad, None, force=False)
    with pytest.raises(ValueError, match="pass --force"):
        export_target(pretrained.DEFAULT, None, force=False)
    assert export_target(pretrained.DEFAULT, None, force=True) == pretrained.MODELS_DIR / pretrained.DEFAULT
    model = tmp_path / "m"
    model.mkdir()
    (model / pretrained.CARD).write_text("{}")
    (model / "weights.pt").write_bytes(b"w")
    with pytest.raises(ValueError, match="pass --force"):
        export_target("m", model, force=False)
    kept = backup_model(model)
    assert kept.parent == tmp_path / BACKUPS and (kept / "weights.pt").read_bytes() == b"w"


@pytest.mark.parametrize("card, match", [
    ({}, "missing"), ("[1]", "a JSON object"), ("not json", "not a readable model card"),
    ("format-null", "field 'format' is None"), ("format-true", "field 'format' is True"),
])
def test_read_card_refusals(tmp_path, card, match):
    from osdbench.method import pretrained

    full = json.loads((pretrained.MODELS_DIR / pretrained.DEFAULT / pretrained.CARD).read_text())
    pretrained.read_card(pretrained.MODELS_DIR / pretrained.DEFAULT)  # the shipped card passes
    text = {"format-null": json.dumps({**full, "format": None}), "format-true": json.dumps({**full, "format": True}),
            "{}": "{}"}.get(card if isinstance(card, str) else "{}", card)
    (tmp_path / pretrained.CARD).write_text(text)
    with pytest.raises(pretrained.PretrainedError, match=match):
        pretrained.read_card(tmp_path)


def _table(tmp_path, rows, std=True):
    import pandas as pd

    df = pd.DataFrame({"row": rows, "seeds": 1, "n_params": 0, "dataset": "cmu", "profile": "p", "git_commit": "0",
                       "mpjpe_mean": 1.0, **({"mpjpe_std": 0.1} if std else {})})
    path = tmp_path / "t.csv"
    df.to_csv(path, index=False)
    return path


def test_read_table_refusals(tmp_path):
    from osdbench.jobs.report import read_table

    assert len(read_table(_table(tmp_path, ["a", "b"]), rows=["a", "b"])) == 2
    with pytest.raises(ValueError, match="row 'a' appears more than once"):
        read_table(_table(tmp_path, ["a", "a"]))
    with pytest.raises(ValueError, match="row 'c' is not a row of this table"):
        read_table(_table(tmp_path, ["a", "c"]), rows=["a", "b"])
    with pytest.raises(ValueError, match="'mpjpe_std' missing"):
        read_table(_table(tmp_path, ["a"], std=False))


# ---------------------------------------------------------------------------------------------
# the viewer's input
# ---------------------------------------------------------------------------------------------
def _refine_output(path: Path, frames: int = 4, fps=25.0):
    kp = np.random.default_rng(0).normal(size=(frames, 26, 3))
    np.savez(path, keypoints=kp, input_keypoints=kp, observation=np.zeros((frames, 67)), fps=fps,
             bone_offsets=np.zeros((26, 3)))


@pytest.mark.parametrize("fps", [np.array([25.0, 30.0]), 0.0, -25.0, 1e-6, 1e9])
def test_view_refuses_bad_frame_rates(tmp_path, fps):
    from osdbench.jobs.view import ViewError, load_scene

    path = tmp_path / "o.npz"
    _refine_output(path, fps=fps)
    with pytest.raises(ViewError, match=r"o.npz: field 'fps'"):
        load_scene(path)


def test_view_refuses_one_frame(tmp_path):
    from osdbench.jobs.view import ViewError, load_scene

    path = tmp_path / "o.npz"
    _refine_output(path, frames=1)
    with pytest.raises(ViewError, match="1 frame"):
        load_scene(path)
    _refine_output(path, frames=3)
    assert load_scene(path).fps == 25.0


# ---------------------------------------------------------------------------------------------
# config lines that mean nothing
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("override, match", [
    ("~seed", "~seed"),
    ("hydra.run.dir=x", "hydra"),
    ("+trainer.typo=1", "typo"),
    ("ablation=", "ablation"),
    ("name=../x", "name"),
    ("name=/abs", "name"),
    ("trainer.limit_train_batches=1.5", "limit_train_batches"),
    ("storage=sqlite:///:memory:", "storage"),
    ("dataset.fps=1e9", "dataset.fps"),
    ("eval_dataset=nope", "eval_dataset"),
    ("dataset.seed=-1", "dataset.seed"),  # once numpy's "expected non-negative integer", naming no key
])
def test_config_refusals(override, match):
    with pytest.raises(ConfigError, match=match):
        compose(["profile=smoke", override])


def test_config_allowed_neighbours():
    """The nearest lines that do mean something still compose."""
    assert compose(["profile=smoke", "name=sub/run"]).name == "sub/run"
    assert compose(["profile=smoke", "trainer.limit_train_batches=4"]).trainer.limit_train_batches == 4
    assert compose(["profile=smoke", "storage=sqlite:///x.db"]).storage == "sqlite:///x.db"


# ---------------------------------------------------------------------------------------------
# BVH files that hang a parser
# ---------------------------------------------------------------------------------------------
BVH_HEAD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 10 0
  }
}
"""


@pytest.mark.parametrize("body, match", [
    ("", "field 'MOTION': missing"),
    ("MOTION\nFrames: 5\nFrame Time: 0.04\n" + "0 0 0 0 0 0\n" * 2, "'Frames: 5' but 2 data lines"),
    ("MOTION\nFrames: 2\nFrame Time: 0.04\n" + "0 0 0 0 0\n" * 2, "10 values for 2 frames of 6 channels"),
    ("MOTION\nFrames: 2\nFrame Time: 0\n" + "0 0 0 0 0 0\n" * 2, "field 'Frame Time'"),
    ("MOTION\nFrames: 99999999999\nFrame Time: 0.04\n", "field 'Frames'"),
])
def test_check_bvh_refusals(tmp_path, body, match):
    from osdbench.data.mocap_files import check_bvh

    path = tmp_path / "a.bvh"
    path.write_text(BVH_HEAD + body)
    with pytest.raises(DataError, match=rf"a.bvh: .*{match}"):
        check_bvh(path)


def test_check_bvh_channels_binary_and_good(tmp_path):
    from osdbench.data.mocap_files import check_bvh

    path = tmp_path / "a.bvh"
    path.write_text(BVH_HEAD.replace("Yrotation", "Wrotation") + "MOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0 0 0 0\n")
    with pytest.raises(DataError, match="line 5: field 'CHANNELS': unknown channel"):
        check_bvh(path)
    path.write_bytes(b"\xff\xfe\x00" * 10)
    with pytest.raises(DataError, match="binary"):
        check_bvh(path)
    path.write_text(BVH_HEAD + "MOTION\nFrames: 2\nFrame Time: 0.04\n" + "0 1 2 3 4 5\n" * 2)
    assert check_bvh(path) == 2


# ---------------------------------------------------------------------------------------------
# the online tracker
# ---------------------------------------------------------------------------------------------
QUAMO = ["filter=none", "dynamics=quamo", "trainer=quamo", "profile=smoke"]


@pytest.mark.parametrize("velocity", ["zero", "observed", "learned"])
def test_quamo_online_equals_offline(smoke_windows, velocity):
    """A controller that owns its loop (QuaMo) starts its own velocity online as offline, whatever the
    starting-velocity rule of the other rows says (the paper profile's ``learned`` crashed it)."""
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker

    system = OSDSystem.from_config(compose(QUAMO + [f"model.initial_velocity={velocity}"])).eval()
    obs = smoke_windows[:2, :10]
    with torch.no_grad():
        offline = system.rollout(obs)["q"]
    tracker = OnlineTracker(system)
    online = torch.stack([tracker.step(obs[:, t]) for t in range(obs.shape[1])], 1)
    assert torch.allclose(online, offline, atol=1e-6)


def test_tracker_returns_a_copy_and_checks_subject(smoke_windows):
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker

    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd"]))
    obs = smoke_windows[:1, :4]
    a, b = OnlineTracker(system), OnlineTracker(system)
    for t in range(4):
        pa = a.step(obs[:, t])
        pa += 1.0  # the caller edits its pose, in place and through numpy
        pa.numpy()[..., 2] += 1.0
        pb = b.step(obs[:, t])
        assert torch.allclose(pa[..., :2] - 1.0, pb[..., :2], atol=1e-6), t
        assert torch.allclose(pa[..., 3:] - 1.0, pb[..., 3:], atol=1e-6), t
    with pytest.raises(ValueError, match=r"subject: expected bone log scales of shape \(26,\)"):
        OnlineTracker(system, subject=np.zeros(25))
    with pytest.raises(ValueError, match="NaN"):
        OnlineTracker(system, subject=np.full(26, np.nan))


# ---------------------------------------------------------------------------------------------
# the lines of what no command caught
# ---------------------------------------------------------------------------------------------
def test_one_line_hand_cases():
    from osdbench.plumbing.errors import one_line, storage_fault

    full = sqlite3.OperationalError("database or disk is full")
    assert "free some space" in one_line(full) and "resume" in one_line(full)
    wrapped = RuntimeError("optuna")
    wrapped.__cause__ = sqlite3.OperationalError("attempt to write a readonly database")
    assert "read-only" in storage_fault(wrapped)
    assert storage_fault(ValueError("x")) is None
    line = one_line(IsADirectoryError(21, "Is a directory", "runs/x/config.yaml"))
    assert line.startswith("runs/x/config.yaml: Is a directory; a folder stands")
    assert one_line(OSError(28, "No space left on device", "r.csv")).startswith("r.csv: no space left")
    assert "rerun with -v" in one_line(KeyError("k"))
    assert "\n" not in one_line(RuntimeError("two\nlines"))


def test_retarget_cmu_refuses_to_replace_the_asset_without_force(tmp_path):
    from osdbench.data.cmu import asset_path
    from osdbench.jobs.data_commands import retarget_cmu

    clip = {"file": "a.bvh", "path": "a.bvh", "rig": "cmu", "fps": 120, "subject": 1, "kind": "walk", "license": "cmu"}
    (tmp_path / "manifest.json").write_text(json.dumps([clip]))
    asset = asset_path()
    before = asset.stat().st_mtime_ns
    backups = sorted((asset.parent / ".backups").glob("*")) if (asset.parent / ".backups").exists() else []
    with pytest.raises(ValueError, match="pass --force"):
        retarget_cmu(compose(["dataset=cmu"]), str(tmp_path))
    (tmp_path / "manifest.json").write_text("[]")  # an empty manifest: refused before the backup, even with force
    with pytest.raises(DataError, match="non-empty list"):
        retarget_cmu(compose(["dataset=cmu"]), str(tmp_path), force=True)
    assert asset.stat().st_mtime_ns == before
    assert (sorted((asset.parent / ".backups").glob("*")) if (asset.parent / ".backups").exists() else []) == backups


def test_retarget_manifest_checked(tmp_path):
    from osdbench.data.cmu import retarget

    for text, match in (("[]", "non-empty list"), ("{", "not valid JSON"), ('[{"file": "a"}]', "clip 0: field 'rig'")):
        (tmp_path / "manifest.json").write_text(text)
        with pytest.raises(DataError, match=match):
            retarget(tmp_path, tmp_path / "out.npz", compose(["dataset=cmu"]).dataset)
    assert not (tmp_path / "out.npz").exists()
