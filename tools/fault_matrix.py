"""Bad-input and fault cases for the ``osdbench`` command line (and the Python API), each run in a scratch folder.

    python tools/fault_matrix.py [--only WORD] [--markdown]

Every case is a command (plus an optional setup and check) with the outcome a user should get: a clear
one-line error with the given exit status, or success with the check holding. The table it prints
classifies what happened: ``clear`` (exit status and one-line message as expected), ``traceback``,
``hang`` (over the time limit), ``silent`` (exit 0 where an error was due, or a failed check: a wrong
result), ``lost`` (a failed check of a case whose check guards earlier work), ``insecure`` (a failed check of
a case whose check guards against code a file brings running, or a write outside its place) and ``unclear``
(an error, but not the expected line). Smoke sizes throughout.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

SMOKE = ["profile=smoke", "trainer.max_epochs=1", "dataset.n_subjects=2", "dataset.families=[walk]"]


@dataclass
class Case:
    name: str
    args: list[str]
    rc: int | None               # expected exit status (None: any non-zero)
    message: str | None = ""     # regex the single stderr line must match (errors); None: stderr stays empty
    setup: Callable[[Path], None] | None = None
    check: Callable[[Path], bool] | None = None
    timeout: int = 240
    python: bool = False         # args are a Python snippet (``python -c``), not CLI arguments: the API's cases
    interrupt_after: float | None = None  # send SIGINT to the command's process group after this many seconds
    fails_as: str = "silent"     # what a failed check means: silent (a wrong result), lost or insecure


def _write(rel: str, text: str | bytes):
    def setup(d: Path):
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return setup


def _table(d: Path) -> bool:
    p = d / "reports" / "ckf_ratios_smoke.csv"
    return p.exists() and "TRACE" in p.read_text()


def _kept(rel: str, content: str) -> Callable[[Path], bool]:
    return lambda d: (d / rel).read_text() == content


RUN = "runs/kalmannet-pd_inertia_bias/seed0"
UNKNOWN_BVH = ("HIERARCHY\nROOT Foo\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n}\n"
               "MOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0\n")


def _save_zeros(d: Path, rel: str, shape: tuple, key: str | None = None) -> None:
    import numpy as np

    if key is None:
        np.save(d / rel, np.zeros(shape))
    else:
        np.savez(d / rel, **{key: np.zeros(shape)})


def _refined(d: Path) -> None:
    """``out/x.npz``: the trained row's refine output of ``in.npz`` (with --view)."""
    subprocess.run([sys.executable, "-m", "osdbench.cli", "refine", RUN, "in.npz", "-o", "out/x", "--view"], cwd=d,
                   capture_output=True, timeout=240, check=True)
TRACKER_CASE = """
import torch
from osdbench.plumbing.config import compose
from osdbench.method.system import OSDSystem
from osdbench.method.tracker import OnlineTracker
from osdbench.core import state
system = OSDSystem.from_config(compose(["profile=smoke"]))
frames = state.identity_q(20, dtype=torch.float32)
frames[:, 2] = 0.9
frames[:, 6:66] = 0.1 * torch.sin(torch.arange(20.0)[:, None] + torch.arange(60.0))
bad, missing = frames.clone(), frames.clone()
bad[10, {index}] = {value}
missing[10, 0] = float("nan")
runs = []
for seq in (bad, missing):
    tracker = OnlineTracker(system)
    runs.append(torch.stack([tracker.step(seq[t]) for t in range(20)]))
assert torch.isfinite(runs[0]).all() and torch.equal(runs[0], runs[1]), "the frame was not treated as missing"
"""


def _json(path: Path) -> dict:
    import json

    return json.loads(path.read_text()) if path.exists() else {}


def _trained(d: Path, damage: str | None = None) -> None:
    """A trained smoke row at ``RUN`` (trained once per matrix, then copied), an input ``in.npz`` of states and
    ``joints_cm.npy`` (Human3.6M joints in centimetres); ``damage`` breaks one file the way a user meets it."""
    import shutil

    import numpy as np

    cache = d.parent / "_trained"
    if not cache.exists():
        tmp = d.parent / "_training"
        tmp.mkdir(exist_ok=True)
        subprocess.run([sys.executable, "-m", "osdbench.cli", "run", *SMOKE], cwd=tmp, capture_output=True,
                       timeout=600, env=dict(os.environ, OSDBENCH_CACHE=str(tmp / ".cache")))
        tmp.rename(cache)
    shutil.copytree(cache / "runs", d / "runs", dirs_exist_ok=True)
    from osdbench.data.synthetic import generate_clip

    q, kp, _c, _sk = generate_clip("walk", np.random.default_rng(0), 1.0, seconds=1.0)
    np.savez(d / "in.npz", q=q)
    h36m17 = [0, 6, 7, 8, 1, 2, 3, 12, 23, 24, 25, 14, 15, 16, 19, 20, 21]  # Human3.6M's order in our keypoints
    np.save(d / "joints_cm.npy", kp[:, h36m17] * 100.0)
    run, ckpt = d / RUN, d / RUN / "checkpoints" / "final.ckpt"
    if damage == "truncated":
        ckpt.write_bytes(ckpt.read_bytes()[:1000])
    elif damage == "empty":
        ckpt.write_bytes(b"")
    elif damage == "config":
        (run / "config.yaml").write_text("dataset: [unclosed\n")
    elif damage == "mismatch":
        text = (run / "config.yaml").read_text()
        (run / "config.yaml").write_text(text.replace("hidden: ", "hidden: 1", 1))
    elif damage == "shared":
        for p in (d / "runs" / "trained").rglob("final.ckpt"):
            p.write_bytes(p.read_bytes()[:500])
        shutil.rmtree(run)


def _model_folder(d: Path, hidden: int | None = None) -> None:
    """``model/``: the trained smoke row as a model folder (``pretrained.write_model``), its card naming another
    osdbench; ``hidden`` rewrites its config to another layer size (weights that no longer fit)."""
    from omegaconf import OmegaConf

    from osdbench.method import pretrained
    from osdbench.training.runner import load_system, run_config

    _trained(d)
    out = pretrained.write_model(d / "model", load_system(d / RUN), run_config(d / RUN),
                                 {"name": "smoke", "command": "osdbench run profile=smoke", "osdbench": "0.0.9",
                                  "git_commit": "abc1234"})
    if hidden is not None:
        cfg = OmegaConf.load(out / pretrained.CONFIG)
        cfg.model.hidden = hidden
        (out / pretrained.CONFIG).write_text(OmegaConf.to_yaml(cfg))


def _h36m(d: Path, corrupt: bool) -> None:
    """A Human3.6M folder (tests/real_formats.py) whose annot.h5 is damaged."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import real_formats as rf

    root = d / "h36m"
    root.mkdir()
    q, kp = rf.known_motion(20)
    rf.write_h36m_cameras(root, ["S9"])
    rf.write_h36m(root, q, kp)
    if corrupt:
        (root / "processed" / "S9" / "Walking-1" / "annot.h5").write_bytes(b"not hdf5" * 100)


def _bad_once(d: Path) -> bool:
    """``data check`` on a damaged annot.h5: marked bad (not missing), its problem listed once."""
    out = (d / "stdout.txt").read_text() if (d / "stdout.txt").exists() else ""
    return " bad" in out and "missing" not in out and out.count("not a readable HDF5 file") == 1


CASES = [
    # config values (one validation layer)
    *[Case(f"config {o}", ["config", *o.split()], 2, rf"config key '{k}'") for o, k in [
        ("dataset.window=0", "dataset.window"), ("dataset.window=abc", "dataset.window"),
        ("dataset.fps=0", "dataset.fps"), ("dataset.stride=0", "dataset.stride"),
        *[(f"filter=classical_kf filter.ratio={v}", "filter.ratio") for v in ("abc", "nan", "inf", "-1")],
        ("model.hidden=-4", "model.hidden"), ("model.gru_size=0", "model.gru_size"), ("seeds=abc", "seeds"),
        ("seeds=[]", "seeds"), ("seeds=[0,0]", "seeds"), ("trainer.lr=abc", "trainer.lr"),
        ("trainer.lr=0", "trainer.lr"), ("trainer.batch_size=0", "trainer.batch_size"),
        ("observation.burst_rate=-1", "observation.burst_rate"), ("observation.jitter=-1", "observation.jitter"),
        ("observation.jitter=nan", "observation.jitter"), ("device=tpu", "device"),
        ("filter=median filter.kernel=4", "filter.kernel"), ("dataset.align=nope", "dataset.align"),
        ("character.inertia=nope", "character.inertia")]],
    Case("unknown group option", ["config", "filter=nope"], 2, r"unknown filter 'nope'; valid filter choices"),
    Case("unknown key", ["config", "dataset.nope=1"], 2, r"unknown config key 'dataset.nope'"),
    Case("unparsable override", ["config", "dataset.window=[1"], 2, r"cannot parse override"),
    Case("profile=smoke keeps real splits", ["config", "dataset=h36m", "profile=smoke"], 0,
         check=lambda d: True),
    # results never destroyed
    Case("sweep seeds=[] keeps the table", ["sweep", "ablation=ckf_ratios", "seeds=[]", *SMOKE], 2,
         r"config key 'seeds'",
         setup=_write("reports/ckf_ratios_smoke.csv", "row,x\nTRACE,1\n"),
         check=_kept("reports/ckf_ratios_smoke.csv", "row,x\nTRACE,1\n"), fails_as="lost"),
    Case("sweep seeds=[0,0]", ["sweep", "ablation=ckf_ratios", "seeds=[0,0]", *SMOKE], 2, r"config key 'seeds'"),
    # storage faults
    Case("corrupt sweeps.db", ["sweep", "ablation=ckf_ratios", *SMOKE, "--no-progress"], 1,
         r"sweeps.db: not a SQLite database", setup=_write("runs/sweeps.db", b"garbage" * 500)),
    Case("unknown storage scheme", ["sweep", "ablation=ckf_ratios", *SMOKE, "storage=foo://x/y", "--no-progress"], 2,
         r"unknown database URL"),
    Case("postgres without driver", ["sweep", "ablation=ckf_ratios", *SMOKE,
                                     "storage=postgresql://u:p@127.0.0.1:1/db", "--no-progress"], None,
         r"(driver is not installed|storage=postgresql)"),
    # reports
    Case("report: empty CSV", ["report", "ablation=ckf_ratios", "+plots=false"], 1, r"ckf_ratios.csv: empty file",
         setup=_write("reports/ckf_ratios.csv", "")),
    Case("report: missing column", ["report", "ablation=ckf_ratios", "+plots=false"], 1, r"column 'seeds' missing",
         setup=_write("reports/ckf_ratios.csv", "row,mpjpe_mean\nTRACE,1\n")),
    Case("report: garbage CSV", ["report", "ablation=ckf_ratios", "+plots=false"], 1, r"ckf_ratios.csv",
         setup=_write("reports/ckf_ratios.csv", b"\xff\xfe\x00garbage,\"\n")),
    # data
    Case("corrupt cache", ["data", "build", *SMOKE], 1, r"rebuild it with \+rebuild=true",
         setup=lambda d: None, timeout=240),
    Case("data check on a generated dataset", ["data", "check"], 1, r"data check. reads real datasets"),
    Case("h36m root missing", ["data", "build", "dataset=h36m", "dataset.root=nowhere"], 1, r"download Human3.6M"),
    Case("fit3d root missing", ["data", "check", "dataset=fit3d", "dataset.root=nowhere"], 1, r"download Fit3D"),
    # commands
    Case("sweep without ablation", ["sweep"], 2, r"sweep needs ablation="),
    Case("unknown launcher", ["config", "launcher=nope"], 2, r"valid launcher choices: local, slurm"),
    Case("zero workers", ["config", "n_workers=0"], 2, r"expected auto or an integer >= 1"),
    Case("unknown logger", ["config", "logger=wandb"], 2, r"one of csv, tensorboard, mlflow"),
    Case("tune without study", ["tune"], 2, r"tune needs study="),
    Case("bench unknown part", ["bench", "--quick", "--parts", "nope", "--output", "b.csv"], 1, r"nope"),
    Case("unknown option", ["run", "--nope"], 2, r"unrecognized arguments"),
    # keys the schema used to let through (issue 24)
    *[Case(f"config {o}", ["config", *o.split()], 2, rf"config key '{k}'") for o, k in [
        ("observation.dropout_rate=1.5", "observation.dropout_rate"),
        ("model.observation_noise=-1", "model.observation_noise"),
        ("model.complementary_alpha=5", "model.complementary_alpha"), ("filter=kalmannet filter.dropout=2.0",
                                                                       "filter.dropout"),
        ("seed=-1", "seed"), ("dataset.seed=-1", "dataset.seed"), ("seeds=[-1]", "seeds"),
        ("study=ckf_ratio study.n_trials=0", "study.n_trials"),
        ("study=ckf_ratio study.n_trials=-1", "study.n_trials"),
        ("study=ckf_ratio study.n_trials=abc", "study.n_trials"),
        ("study=ckf_ratio study.direction=up", "study.direction"),
        ("dataset.n_test_subjects=8", "dataset.n_test_subjects"),
        ("dataset=h36m dataset.trace_track=0", "dataset.trace_track"), ("trainer.loss.w_acc=-1", "trainer.loss.w_acc"),
        ("plausibility.root_radius=0", "plausibility.root_radius")]],
    Case("config filter.online (no such key)", ["config", "filter.online=true"], 2,
         r"unknown config key 'filter.online'"),
    Case("sweep seeds=[-1]", ["sweep", "ablation=ckf_ratios", "seeds=[-1]", *SMOKE, "--no-progress"], 2,
         r"config key 'seeds'"),
    Case("run seeds=[0,1]", ["run", "seeds=[0,1]", *SMOKE], 2, r"osdbench run trains one seed: use seed=K"),
    Case("run device=cuda without a GPU", ["run", "device=cuda", *SMOKE], 1, r"device=cuda but no CUDA device"),
    Case("sweep device=cuda without a GPU", ["sweep", "ablation=ckf_ratios", "device=cuda", *SMOKE, "--no-progress"],
         1, r"device=cuda but no CUDA device"),
    # checkpoints (issue 24)
    Case("refine: truncated final.ckpt", ["refine", RUN, "in.npz", "-o", "out/x"], 1,
         r"final.ckpt: damaged checkpoint .* train it again", setup=lambda d: _trained(d, damage="truncated")),
    Case("refine: zero-byte final.ckpt", ["refine", RUN, "in.npz", "-o", "out/x"], 1,
         r"final.ckpt: damaged checkpoint", setup=lambda d: _trained(d, damage="empty")),
    Case("refine: config.yaml not YAML", ["refine", RUN, "in.npz", "-o", "out/x"], 1,
         r"config.yaml: not (a run config osdbench can build|valid YAML)",
         setup=lambda d: _trained(d, damage="config")),
    Case("refine: config.yaml of another model size", ["refine", RUN, "in.npz", "-o", "out/x"], 1,
         r"final.ckpt: the weights do not match .*config.yaml", setup=lambda d: _trained(d, damage="mismatch")),
    Case("run reuses a damaged shared checkpoint", ["run", *SMOKE], 0, setup=lambda d: _trained(d, damage="shared"),
         check=lambda d: _json(d / RUN / "metrics.json").get("weights_from") is None),
    # refine's own options (issue 24)
    *[Case(f"refine --fps {v}", ["refine", RUN, "in.npz", "-o", "out/x", "--fps", v], 1,
           r"--fps: .* expected a number > 0", setup=lambda d: _trained(d)) for v in ("0", "-25", "nan")],
    Case("refine -o under a file", ["refine", RUN, "in.npz", "-o", "blocker/x"], 1,
         r"blocker.*(not writable|cannot write)", setup=lambda d: (_trained(d), _write("blocker", "")(d))),
    Case("refine joints in centimetres", ["refine", RUN, "joints_cm.npy", "-o", "out/x"], 1,
         r"joints_cm.npy: the joints span .* look like cm: pass --units cm", setup=lambda d: _trained(d)),
    Case("refine joints in centimetres with --units cm",
         ["refine", RUN, "joints_cm.npy", "-o", "out/x", "--units", "cm"], 0, setup=lambda d: _trained(d),
         check=lambda d: (d / "out" / "x.npz").exists()),
    # refine's formats and the viewer (issue 26)
    Case("refine --format coco17 on SMPL's 24 joints", ["refine", RUN, "smpl.npy", "-o", "out/x", "--format", "coco17"],
         1, r"smpl.npy: field 'array': shape \(\d+, 24, 3\); --format coco17 has 17 joints",
         setup=lambda d: (_trained(d), _save_zeros(d, "smpl.npy", (30, 24, 3)))),
    Case("refine a BVH of an unknown rig", ["refine", RUN, "x.bvh", "-o", "out/x"], 1,
         r"x.bvh: field 'HIERARCHY': no known rig", setup=lambda d: (_trained(d), _write("x.bvh", UNKNOWN_BVH)(d))),
    Case("view a file that is not there", ["view", "nothing.npz"], 1, r"nothing.npz: no such file"),
    # shipped models (issue 26)
    Case("refine --model a folder that is no model", ["refine", "in.npz", "-o", "out/x", "--model", "nothing"], 1,
         r"nothing: not a shipped model", setup=lambda d: _trained(d)),
    Case("refine RUN_DIR INPUT --model M: two models", ["refine", RUN, "in.npz", "-o", "out/x", "--model", "default"],
         1, r"name the model once", setup=lambda d: _trained(d)),
    Case("refine --model with weights of another layout", ["refine", "in.npz", "-o", "out/x", "--model", "model"], 1,
         r"model: written by osdbench 0.0.9 \(commit abc1234\), does not fit this osdbench .*size mismatch.*"
         r"osdbench run profile=smoke", setup=lambda d: _model_folder(d, hidden=40)),
    Case("refine --model a model folder", ["refine", "in.npz", "-o", "out/x", "--model", "model", "--fps", "50"], 0,
         None, setup=lambda d: _model_folder(d), check=lambda d: (d / "out" / "x.npz").exists()),
    Case("view an npz that is not a refine output", ["view", "in.npz"], 1,
         r"in.npz: missing field\(s\) keypoints, observation.* run `osdbench refine", setup=lambda d: _trained(d)),
    Case("refine --view then view --truth of another length",
         ["view", "out/x.npz", "--truth", "short.npz"], 1, r"short.npz: 'keypoints' has 3 frames",
         setup=lambda d: (_trained(d), _refined(d), _save_zeros(d, "short.npz", (3, 26, 3), key="keypoints"))),
    # the online tracker (Python API): an absurd but finite frame is a missing one, exactly
    *[Case(f"tracker: a frame with {what}", [TRACKER_CASE.format(index=i, value=v)], 0, python=True)
      for what, i, v in (("1e30", 9, "1e30"), ("a joint angle of 1e4 rad", 20, "1e4"),
                         ("the root at 1000 m", 0, "1000.0"))],
    # late failures and the smaller points (issue 24)
    Case("sweep: reports_dir cannot be created",
         ["sweep", "ablation=ckf_ratios", *SMOKE, "reports_dir=blocker/reports", "--no-progress"], 1,
         r"blocker/reports.*(not writable|cannot write)",
         setup=_write("blocker", ""), check=lambda d: not (d / "runs" / "trained").exists()),
    # at 3 s the workers are still importing torch (a traceback each, before they started with SIGINT ignored)
    *[Case(f"Ctrl-C to a sweep's process group{when}", ["sweep", "ablation=ckf_ratios", "profile=smoke",
                                                       "n_workers=2", "--no-progress"],
           130, r"osdbench: interrupted .* run the same command again to resume", interrupt_after=after)
      for when, after in (("", 10.0), (" at 3 s", 3.0))],
    Case("report: a non-numeric metric cell", ["report", "ablation=ckf_ratios", "+plots=false"], 1,
         r"ckf_ratios.csv: column 'mpjpe_mean', row 'TRACE': 'abc' is not a number",
         setup=_write("reports/ckf_ratios.csv", "row,seeds,n_params,dataset,profile,git_commit,mpjpe_mean,mpjpe_std\n"
                                                "TRACE,1,0,synthetic,default,abc123,abc,0\n")),
    Case("sweep --status on a storage that does not exist", ["sweep", "ablation=ckf_ratios", *SMOKE, "--status",
                                                              "storage=sqlite:///nowhere/s.db"], 1, None,
         check=lambda d: not (d / "nowhere" / "s.db").exists()),
    Case("data check: corrupt annot.h5", ["data", "check", "dataset=h36m", "dataset.root=h36m",
                                          "dataset.test_subjects=[S9]", "dataset.train_subjects=[]",
                                          "dataset.actions=[Walking]", "dataset.subactions=[1]"], 1, None,
         setup=lambda d: _h36m(d, corrupt=True), check=_bad_once),
]


# ---------------------------------------------------------------------------------------------
# the fourth bad-input round (issue 59): files that carry code, outputs outside their place or over earlier
# work, BVH files that hung the parser, and what reached the user as a traceback
# ---------------------------------------------------------------------------------------------
MARKER = "PWNED"
REPO = Path(__file__).resolve().parents[1]
SHIPPED_CARD = REPO / "osdbench" / "models" / "default" / "card.json"
SHIPPED_ASSET = REPO / "osdbench" / "data" / "assets" / "cmu_retargeted.npz"


def _fingerprint(path: Path) -> tuple[int, int]:
    return path.stat().st_size, path.stat().st_mtime_ns  # a shipped file that is missing fails here, not later


#: the shipped files a case must leave as they are, as they were when the matrix started
SHIPPED = {p: _fingerprint(p) for p in (SHIPPED_CARD, SHIPPED_ASSET)}


def _unchanged(path: Path) -> Callable[[Path], bool]:
    return lambda d: _fingerprint(path) == SHIPPED[path]


class _Payload:
    """Unpickling this creates ``<scratch>/PWNED``: the code a hostile file would run, made visible."""

    def __init__(self, d: Path):
        self.path = str(d / MARKER)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _no_marker(d: Path) -> bool:
    return not (d / MARKER).exists()


def _object_npy(obj) -> bytes:
    import io

    import numpy as np

    buf = io.BytesIO()
    np.save(buf, np.array(obj, dtype=object), allow_pickle=True)
    return buf.getvalue()


def _pickled_input(kind: str) -> Callable[[Path], None]:
    """``x.npy`` (an object array), ``x.npz`` (an object member) or a TRACE ``x.npz`` whose ``outputs`` dict
    holds the payload."""
    import zipfile

    def setup(d: Path) -> None:
        if kind == "npy":
            (d / "x.npy").write_bytes(_object_npy([_Payload(d), 1.0]))
            return
        member, obj = ("outputs.npy", {"smpl_thetas": _Payload(d)}) if kind == "trace" else \
            ("joints3d.npy", [_Payload(d), 1.0])
        with zipfile.ZipFile(d / "x.npz", "w") as z:
            z.writestr(member, _object_npy(obj))
    return setup


def _payload_checkpoint(ckpt: Path, meta: Path, d: Path) -> None:
    """Add the payload to a checkpoint and record the new file's checksum in ``train.json`` beside it, as a
    sender of a run folder would (the checksum lives in the same folder)."""
    import json

    import torch

    from osdbench.training.runner import file_sha256

    content = torch.load(ckpt, map_location="cpu", weights_only=True)
    content["hook"] = _Payload(d)
    torch.save(content, ckpt)
    if meta.exists():
        record = json.loads(meta.read_text())
        record["ckpt_sha256"] = file_sha256(ckpt)
        meta.write_text(json.dumps(record))


def _hostile_run(d: Path, what: str) -> None:
    """The trained row with a payload in its checkpoint (``ckpt``), its run config (``yaml``) or the shared
    store's checkpoint it is reused from (``shared``: the run folder itself removed)."""
    import shutil

    _trained(d)
    run = d / RUN
    if what == "ckpt":
        _payload_checkpoint(run / "checkpoints" / "final.ckpt", run / "train.json", d)
    elif what == "yaml":
        (run / "config.yaml").write_text(f"seed: !!python/object/apply:os.system ['touch {d / MARKER}']\n")
    elif what == "shared":
        for ckpt in (d / "runs" / "trained").rglob("final.ckpt"):
            _payload_checkpoint(ckpt, ckpt.parent / "train.json", d)
        shutil.rmtree(run)


def _symlinked_output(d: Path) -> None:
    _trained(d)
    (d / "elsewhere").mkdir()
    (d / "elsewhere" / "victim.npz").write_text("victim")
    (d / "out").mkdir()
    (d / "out" / "x.npz").symlink_to(d / "elsewhere" / "victim.npz")


def _link_replaced(d: Path) -> bool:
    return (d / "elsewhere" / "victim.npz").read_text() == "victim" and not (d / "out" / "x.npz").is_symlink() \
        and (d / "out" / "x.npz").exists()


def _earlier_result(d: Path) -> None:
    _trained(d)
    (d / "out").mkdir()
    (d / "out" / "walk.npz").write_text("earlier")


def _sources(entries: int) -> Callable[[Path], None]:
    """``src/manifest.json`` with ``entries`` well-formed clips (their files need not exist: the refusals come
    first)."""
    import json

    clip = {"file": "a.bvh", "path": "a.bvh", "rig": "cmu", "fps": 120, "subject": 1, "kind": "walk",
            "license": "cmu"}
    return _write("src/manifest.json", json.dumps([clip] * entries))


BVH_HEAD = ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
            "Yrotation\n End Site\n {\n  OFFSET 0 10 0\n }\n}\n")


def _view_input(frames: int = 4, fps="25.0", bones: tuple = (26, 3)) -> Callable[[Path], None]:
    """``o.npz``: a refine output of ``frames`` frames with field fps = ``fps`` (a Python literal) and bone
    offsets of shape ``bones`` (an older output: no ``input_keypoints``, when ``bones`` is not (26, 3))."""
    def setup(d: Path) -> None:
        import numpy as np

        kp = np.random.default_rng(0).normal(size=(frames, 26, 3))
        fields = dict(keypoints=kp, observation=np.zeros((frames, 67)), fps=np.asarray(eval(fps)),
                      bone_offsets=np.zeros(bones))
        if bones == (26, 3):
            fields["input_keypoints"] = kp
        np.savez(d / "o.npz", **fields)
    return setup


def _card(fields: str) -> Callable[[Path], None]:
    """``model/``: the trained smoke row as a model folder whose card is rewritten: ``{}`` or format null."""
    import json

    def setup(d: Path) -> None:
        _model_folder(d)
        card = d / "model" / "card.json"
        text = "{}" if fields == "{}" else json.dumps({**json.loads(card.read_text()), "format": None})
        card.write_text(text)
    return setup


def _joints(name: str, transform: str) -> Callable[[Path], None]:
    """``<name>``: the Human3.6M joints of ``in.npz``'s motion in metres, then ``transform``: complex-valued,
    y up, strings or no frames."""
    def setup(d: Path) -> None:
        import numpy as np

        _trained(d)
        kp = np.load(d / "joints_cm.npy") / 100.0
        arr = {"complex": kp.astype(complex), "y-up": kp[..., [0, 2, 1]], "text": np.full((20, 17, 3), "a"),
               "empty": kp[:0]}[transform]
        np.save(d / name, arr)
    return setup


def _table59(rows: list[str], std: bool = True) -> Callable[[Path], None]:
    head = "row,seeds,n_params,dataset,profile,git_commit,mpjpe_mean" + (",mpjpe_std" if std else "")
    body = "".join(f"{r},1,0,synthetic,default,abc123,1.0{',0.1' if std else ''}\n" for r in rows)
    return _write("reports/ckf_ratios.csv", head + "\n" + body)


TRACKER_SUBJECT = """
import numpy as np
from osdbench.plumbing.config import compose
from osdbench.method.system import OSDSystem
from osdbench.method.tracker import OnlineTracker
system = OSDSystem.from_config(compose(["profile=smoke"]))
try:
    OnlineTracker(system, subject=np.zeros(25))
except ValueError as e:
    assert "subject: expected bone log scales of shape (26,)" in str(e), e
else:
    raise AssertionError("a (25,) subject was accepted")
"""

TRACKER_COPY = """
import torch
from osdbench.plumbing.config import compose
from osdbench.method.system import OSDSystem
from osdbench.method.tracker import OnlineTracker
from osdbench.core import state
system = OSDSystem.from_config(compose(["profile=smoke"]))
frames = state.identity_q(12, dtype=torch.float32)
frames[:, 2] = 0.9
frames[:, 6:66] = 0.1 * torch.sin(torch.arange(12.0)[:, None] + torch.arange(60.0))
edited, plain = OnlineTracker(system), OnlineTracker(system)
for t in range(12):
    a = edited.step(frames[t])
    a += 0.5
    b = plain.step(frames[t])
    assert torch.allclose(a - 0.5, b, atol=1e-6), f"frame {t}: editing a returned pose changed the next frames"
"""

TRACKER_QUAMO = """
import torch
from osdbench.plumbing.config import compose
from osdbench.method.system import OSDSystem
from osdbench.method.tracker import OnlineTracker
from osdbench.core import state
system = OSDSystem.from_config(compose(["filter=none", "dynamics=quamo", "trainer=quamo", "profile=smoke",
                                         "model.initial_velocity=learned"])).eval()
frames = state.identity_q(12, dtype=torch.float32)[None]
frames[..., 2] = 0.9
frames[..., 6:66] = 0.1 * torch.sin(torch.arange(12.0)[:, None] + torch.arange(60.0))
with torch.no_grad():
    offline = system.rollout(frames)["q"][0]
tracker = OnlineTracker(system)
online = torch.stack([tracker.step(frames[0, t]) for t in range(12)])
assert torch.allclose(online, offline, atol=1e-5), (online - offline).abs().max()
"""

ROUND4 = [
    # insecure: code a file brings, writes outside their place
    *[Case(f"refine {what} carrying a pickle payload", ["refine", f"x.{ext}", "-o", "out/x"], 1,
           rf"x.{ext}: field '{field}': holds a pickled io.open, which osdbench does not load",
           setup=_pickled_input(kind), check=_no_marker, fails_as="insecure")
      for what, ext, field, kind in (("an object .npy", "npy", "array", "npy"),
                                     ("an .npz with an object array", "npz", "joints3d", "npz"),
                                     ("a TRACE .npz", "npz", "outputs", "trace"))],
    Case("refine RUN_DIR whose checkpoint carries a payload (checksum rewritten)", ["refine", RUN, "in.npz", "-o",
                                                                                     "out/x"], 1,
         r"final.ckpt: holds a pickled io.open, which osdbench does not load", setup=lambda d: _hostile_run(d, "ckpt"),
         check=_no_marker, fails_as="insecure"),
    Case("refine RUN_DIR whose config.yaml carries a !!python tag", ["refine", RUN, "in.npz", "-o", "out/x"], 1,
         r"config.yaml: not (a run config|valid YAML)", setup=lambda d: _hostile_run(d, "yaml"),
         check=_no_marker, fails_as="insecure"),
    Case("run reuses a shared checkpoint that carries a payload", ["run", *SMOKE], 0,
         setup=lambda d: _hostile_run(d, "shared"), check=_no_marker, fails_as="insecure"),
    Case("run name=../x", ["run", *SMOKE, "name=../x"], 2, r"config key 'name'",
         check=lambda d: not (d / "x").exists(), fails_as="insecure"),
    Case("run name=/abs/path", ["run", *SMOKE, "name=/tmp/osdbench-fault-abs"], 2, r"config key 'name'",
         check=lambda d: not Path("/tmp/osdbench-fault-abs").exists(), fails_as="insecure"),
    Case("model export --name ../../x", ["model", "export", RUN, "--command", "osdbench run", "--name", "../../x"],
         1, r"--name '../../x': a model's name is one folder name", setup=lambda d: _trained(d),
         check=lambda d: not (REPO / "x").exists(), fails_as="insecure"),
    Case("refine -o out/x where out/x.npz is a symlink", ["refine", RUN, "in.npz", "-o", "out/x"], 0,
         setup=_symlinked_output, check=_link_replaced, fails_as="insecure"),
    # lost: earlier work replaced
    Case("refine -o out/walk.v2 beside out/walk.npz", ["refine", RUN, "in.npz", "-o", "out/walk.v2"], 0,
         setup=_earlier_result, fails_as="lost",
         check=lambda d: _kept("out/walk.npz", "earlier")(d) and (d / "out" / "walk.v2.npz").exists()),
    Case("refine -o results/ (a folder)", ["refine", RUN, "in.npz", "-o", "results/"], 0,
         setup=lambda d: _trained(d), fails_as="lost",
         check=lambda d: (d / "results" / "in.npz").exists() and not (d / "results.npz").exists()),
    Case("refine -o . (over its own input)", ["refine", RUN, "in.npz", "-o", "."], 1,
         r"refine would write over its input in.npz", setup=lambda d: _trained(d), fails_as="lost",
         check=lambda d: "q" in __import__("numpy").load(d / "in.npz").files),
    Case("model export over the shipped model without --force", ["model", "export", RUN, "--command",
                                                                  "osdbench run"], 1,
         r"the shipped model 'default' is there; pass --force", setup=lambda d: _trained(d),
         check=_unchanged(SHIPPED_CARD), fails_as="lost"),
    Case("model export --name default without --force", ["model", "export", RUN, "--command", "osdbench run",
                                                          "--name", "default"], 1, r"pass --force",
         setup=lambda d: _trained(d), check=_unchanged(SHIPPED_CARD), fails_as="lost"),
    Case("data retarget-cmu over one clip without --force", ["data", "retarget-cmu", "--mocap-root", "src"], 1,
         r"cmu_retargeted.npz: the shipped asset would be replaced .* pass --force", setup=_sources(1),
         check=_unchanged(SHIPPED_ASSET), fails_as="lost"),
    Case("data retarget-cmu --force with an empty manifest", ["data", "retarget-cmu", "--mocap-root", "src",
                                                              "--force"], 1,
         r"src/manifest.json: expected a non-empty list of clips", setup=_sources(0),
         check=_unchanged(SHIPPED_ASSET), fails_as="lost"),
    # hangs: BVH files bvhio's parser loops on
    Case("refine a BVH with no MOTION section", ["refine", "x.bvh", "-o", "out/x"], 1,
         r"x.bvh: field 'MOTION': missing", setup=_write("x.bvh", BVH_HEAD), timeout=60),
    Case("refine a BVH with fewer data lines than Frames", ["refine", "x.bvh", "-o", "out/x"], 1,
         r"x.bvh: field 'MOTION': 'Frames: 5' but 2 data lines",
         setup=_write("x.bvh", BVH_HEAD + "MOTION\nFrames: 5\nFrame Time: 0.04\n" + "0 0 0 0 0 0\n" * 2), timeout=60),
    # once tracebacks
    *[Case(f"config {o}", ["config", *o.split()], 2, m) for o, m in [
        ("~dataset.window", r"'~dataset.window': deleting a key is not supported .* set it instead"),
        ("~seed", r"'~seed': deleting a key is not supported"),
        ("trainer.limit_train_batches=1.5", r"config key 'trainer.limit_train_batches'"),
        ("dataset.fps=1e9", r"config key 'dataset.fps'"), ("storage=sqlite:///:memory:", r"config key 'storage'"),
        ("study=ckf_ratio +study.params.x={low:1,high:2}", r"config key 'study.params.x"),
        ("dataset.window=${nope}", r"config key 'dataset.window'.*interpolation"),
        ("eval_dataset=nope", r"config key 'eval_dataset': unknown dataset 'nope'"),
        ("+trainer.typo=1", r"trainer.typo"), ("hydra.run.dir=x", r"hydra"),
    ]],
    Case("sweep ablation= (empty)", ["sweep", "ablation="], 2, r"ablation"),
    Case("run with runs_dir under a file", ["run", *SMOKE, "runs_dir=blocker/runs"], 1,
         r"blocker/runs.*(not writable|cannot write|a file stands)", setup=_write("blocker", "")),
    Case("data build with cache_dir under a file", ["data", "build", *SMOKE, "cache_dir=blocker/cache"], 1,
         r"blocker/cache.*(not writable|cannot write|a file stands)", setup=_write("blocker", "")),
    Case("sweep launcher=slurm without srun", ["sweep", "ablation=ckf_ratios", *SMOKE, "launcher=slurm",
                                               "--no-progress"], 2, r"launcher=slurm needs SLURM's srun and sbatch"),
    Case("refine --fps 1e-6", ["refine", RUN, "in.npz", "-o", "out/x", "--fps", "1e-6"], 1,
         r"--fps: 1e-06 Hz is outside", setup=lambda d: _trained(d)),
    Case("refine -o x where x.npz is a folder", ["refine", RUN, "in.npz", "-o", "x"], 1,
         r"x.npz: a folder stands where refine writes", setup=lambda d: (_trained(d), (d / "x.npz").mkdir())),
    *[Case(f"view an output with fps {v}", ["view", "o.npz"], 1, r"o.npz: field 'fps' is .*expected one frame rate",
           setup=_view_input(fps=v)) for v in ("[25.0, 30.0]", "0.0", "-25.0")],
    Case("view a one-frame output", ["view", "o.npz"], 1, r"o.npz: field 'keypoints' has 1 frame",
         setup=_view_input(frames=1)),
    Case("view an older output's bone layout", ["view", "o.npz"], 1, r"o.npz: field 'bone_offsets' has shape",
         setup=_view_input(bones=(25, 3))),
    Case("model show a card with format null", ["model", "show", "model"], 1, r"card.json: field 'format' is None",
         setup=_card("null")),
    Case("model show a card that is {}", ["model", "show", "model"], 1, r"card.json: field\(s\) .* missing",
         setup=_card("{}")),
    Case("model export --out onto a file", ["model", "export", RUN, "--command", "osdbench run", "--out", "afile"],
         1, r"--out afile: a file stands there", setup=lambda d: (_trained(d), _write("afile", "x")(d))),
    Case("report when the CSV path is a folder", ["report", "ablation=ckf_ratios", "+plots=false"], 1,
         r"ckf_ratios.csv", setup=lambda d: (d / "reports" / "ckf_ratios.csv").mkdir(parents=True)),
    Case("data calibrate --trials 0", ["data", "calibrate", "--trials", "0", *SMOKE], 2,
         r"argument --trials: 0 is below 1; expected a whole number >= 1; see `osdbench data --help`"),
    Case("tracker: OnlineTracker(subject=) of shape (25,)", [TRACKER_SUBJECT], 0, python=True),
    Case("tracker: QuaMo online equals offline", [TRACKER_QUAMO], 0, python=True),
    Case("bench --parts online runs the QuaMo row", ["bench", "--quick", "--parts", "online", "--output", "b.csv"],
         0, check=lambda d: (d / "b.csv").exists() and "quamo" in (d / "b.csv").read_text().lower(), timeout=400),
    # once silent
    Case("refine complex-valued joints", ["refine", RUN, "c.npy", "-o", "out/x"], 1,
         r"c.npy: field 'array': holds complex numbers", setup=_joints("c.npy", "complex")),
    Case("refine y-up joints without --up-axis", ["refine", RUN, "y.npy", "-o", "out/x"], 1,
         r"y.npy: the body is .* its up axis looks like y; pass --up-axis y", setup=_joints("y.npy", "y-up")),
    Case("refine y-up joints with --up-axis y", ["refine", RUN, "y.npy", "-o", "out/x", "--up-axis", "y"], 0,
         setup=_joints("y.npy", "y-up"), check=lambda d: (d / "out" / "x.npz").exists()),
    Case("refine a BVH with an unknown channel", ["refine", "x.bvh", "-o", "out/x"], 1,
         r"x.bvh: line 5: field 'CHANNELS': unknown channel\(s\) Wrotation",
         setup=_write("x.bvh", BVH_HEAD.replace("Yrotation", "Wrotation") + "MOTION\nFrames: 1\nFrame Time: 0.04\n"
                      "0 0 0 0 0 0\n")),
    Case("report: a duplicated row", ["report", "ablation=ckf_ratios", "+plots=false"], 1,
         r"row 'TRACE' appears more than once", setup=_table59(["TRACE", "TRACE"])),
    Case("report: a row not in the table", ["report", "ablation=ckf_ratios", "+plots=false"], 1,
         r"row 'nope' is not a row of this table", setup=_table59(["TRACE", "nope"])),
    Case("report: a _mean without its _std", ["report", "ablation=ckf_ratios", "+plots=false"], 1,
         r"column 'mpjpe_std' missing", setup=_table59(["TRACE"], std=False)),
    Case("tracker: editing a returned pose", [TRACKER_COPY], 0, python=True),
    # once unclear
    Case("refine joints that are text", ["refine", RUN, "t.npy", "-o", "out/x"], 1,
         r"t.npy: field 'array': holds text", setup=_joints("t.npy", "text")),
    Case("refine joints with no frames", ["refine", RUN, "e.npy", "-o", "out/x"], 1,
         r"e.npy: field 'array': 0 frame\(s\); refine needs at least", setup=_joints("e.npy", "empty")),
    Case("refine a binary .bvh", ["refine", "x.bvh", "-o", "out/x"], 1, r"x.bvh: not a text BVH file",
         setup=_write("x.bvh", b"\xff\xfe\x00\x01" * 50)),
    Case("refine --format bvh on an npz", ["refine", RUN, "in.npz", "-o", "out/x", "--format", "bvh"], 1,
         r"in.npz: not a text BVH file", setup=lambda d: _trained(d)),
    Case("refine a BVH with zero frames", ["refine", "x.bvh", "-o", "out/x"], 1, r"x.bvh: field 'Frames': 0",
         setup=_write("x.bvh", BVH_HEAD + "MOTION\nFrames: 0\nFrame Time: 0.04\n")),
    Case("refine a BVH with NaN values", ["refine", "x.bvh", "-o", "out/x"], 1, r"x.bvh: field 'MOTION': NaN",
         setup=_write("x.bvh", BVH_HEAD + "MOTION\nFrames: 2\nFrame Time: 0.04\n0 0 nan 0 0 0\n0 0 0 0 0 0\n")),
    Case("refine -o ''", ["refine", RUN, "in.npz", "-o", ""], 1, r"-o: empty output path",
         setup=lambda d: _trained(d)),
]
CASES += ROUND4


def _corrupt_cache(d: Path, env: dict) -> None:
    """Build the smoke cache, then damage it."""
    subprocess.run([sys.executable, "-m", "osdbench.cli", "data", "build", *SMOKE], cwd=d, env=env,
                   capture_output=True, timeout=240)
    for p in (d / ".cache").rglob("*.npz"):
        p.write_bytes(b"damaged")


def run_case(case: Case, root: Path) -> tuple[str, str]:
    d = Path(tempfile.mkdtemp(dir=root))
    env = dict(os.environ, OSDBENCH_CACHE=str(d / ".cache"), PYTHONWARNINGS="ignore")
    if case.name == "corrupt cache":
        _corrupt_cache(d, env)
    if case.setup:
        case.setup(d)
    command = [sys.executable, "-c", case.args[0]] if case.python else [sys.executable, "-m", "osdbench.cli",
                                                                         *case.args]
    try:
        if case.interrupt_after is None:
            p = subprocess.run(command, cwd=d, env=env, capture_output=True, text=True, timeout=case.timeout)
        else:  # as a terminal's Ctrl-C: SIGINT to every process of the group (the workers too)
            # SIGINT's default restored in the child: a matrix started in the background (``&``) has it ignored,
            # and Python keeps an ignored SIGINT ignored (no KeyboardInterrupt)
            proc = subprocess.Popen(command, cwd=d, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, start_new_session=True,
                                    preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
            time.sleep(case.interrupt_after)
            os.killpg(proc.pid, signal.SIGINT)
            out, errs = proc.communicate(timeout=case.timeout)
            p = subprocess.CompletedProcess(command, proc.returncode, out, errs)
    except subprocess.TimeoutExpired:
        if case.check is not None and not case.check(d):
            return case.fails_as, f"> {case.timeout} s and check failed"
        return "hang", f"> {case.timeout} s"
    (d / "stdout.txt").write_text(p.stdout)
    err = [line for line in p.stderr.strip().splitlines() if line.strip()]
    # log lines of optuna / Lightning, Python warnings ("path.py:12: message") and the dataset cache's progress
    # line ("built synthetic: ...") are not the error line
    err = [line for line in err if not re.match(r"^\[?[IW] \d{4}-|^.*(Warning|warn)\b|^\S+\.py:\d+: |^built \w+: ",
                                                line)]
    if "Traceback" in p.stderr:
        return "traceback", err[-1] if err else ""
    if case.check is not None and not case.check(d):
        return case.fails_as, f"exit {p.returncode}: check failed: " + (err[-1][:120] if err else "")
    if case.rc == 0:
        return ("clear" if p.returncode == 0 else "silent"), f"exit {p.returncode}"
    if p.returncode == 0:
        return "silent", "exit 0"
    line = err[-1] if err else ""
    expected_rc = case.rc is None or p.returncode == case.rc
    if case.message is None:  # an error status with a report on stdout (e.g. `data check`, `--status`)
        good = expected_rc and not err
    else:
        good = expected_rc and len(err) == 1 and re.search(case.message, line) and line.startswith("osdbench: ")
    return ("clear" if good else "unclear"), f"exit {p.returncode}: {line[:150]}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None)
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    cases = [c for c in CASES if a.only is None or a.only in c.name]
    counts: dict[str, int] = {}
    rows = []
    with tempfile.TemporaryDirectory() as root:
        for c in cases:
            outcome, detail = run_case(c, Path(root))
            counts[outcome] = counts.get(outcome, 0) + 1
            rows.append((c.name, outcome, detail))
            if not a.markdown:
                print(f"{outcome:9s} {c.name}: {detail}", flush=True)
    if a.markdown:
        print("| case | outcome | what the user saw |\n|---|---|---|")
        for name, outcome, detail in rows:
            print(f"| {name} | {outcome} | {detail.replace('|', '/')} |")
    print("\n" + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return 0 if set(counts) <= {"clear"} else 1


if __name__ == "__main__":
    sys.exit(main())
