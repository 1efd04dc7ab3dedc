"""Bad-input and fault cases for the ``osdbench`` command line (and the Python API), each run in a scratch folder.

    python tools/fault_matrix.py [--only WORD] [--markdown]

Every case is a command (plus an optional setup and check) with the outcome a user should get: a clear
one-line error with the given exit status, or success with the check holding. The table it prints
classifies what happened: ``clear`` (exit status and one-line message as expected), ``traceback``,
``hang`` (over the time limit), ``silent`` (exit 0 where an error was due, or a failed check: a wrong
result or lost data) and ``unclear`` (an error, but not the expected line). Smoke sizes throughout.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
import tempfile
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
         check=_kept("reports/ckf_ratios_smoke.csv", "row,x\nTRACE,1\n")),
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
        ("seed=-1", "seed"), ("seeds=[-1]", "seeds"), ("study=ckf_ratio study.n_trials=0", "study.n_trials"),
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
    Case("Ctrl-C to a sweep's process group", ["sweep", "ablation=ckf_ratios", "profile=smoke", "n_workers=2",
                                                "--no-progress"],
         130, r"osdbench: interrupted .* run the same command again to resume", interrupt_after=10.0),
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
            proc = subprocess.Popen(command, cwd=d, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, start_new_session=True)
            time.sleep(case.interrupt_after)
            os.killpg(proc.pid, signal.SIGINT)
            out, errs = proc.communicate(timeout=case.timeout)
            p = subprocess.CompletedProcess(command, proc.returncode, out, errs)
    except subprocess.TimeoutExpired:
        return "hang", f"> {case.timeout} s"
    (d / "stdout.txt").write_text(p.stdout)
    err = [line for line in p.stderr.strip().splitlines() if line.strip()]
    # log lines of optuna / Lightning, Python warnings ("path.py:12: message") and the dataset cache's progress
    # line ("built synthetic: ...") are not the error line
    err = [line for line in err if not re.match(r"^\[?[IW] \d{4}-|^.*(Warning|warn)\b|^\S+\.py:\d+: |^built \w+: ",
                                                line)]
    if "Traceback" in p.stderr:
        return "traceback", err[-1] if err else ""
    if case.rc == 0:
        ok = p.returncode == 0 and (case.check is None or case.check(d))
        return ("clear" if ok else "silent"), f"exit {p.returncode}"
    if p.returncode == 0:
        return "silent", "exit 0"
    line = err[-1] if err else ""
    expected_rc = case.rc is None or p.returncode == case.rc
    if case.message is None:  # an error status with a report on stdout (e.g. `data check`, `--status`)
        good = expected_rc and not err
    else:
        good = expected_rc and len(err) == 1 and re.search(case.message, line) and line.startswith("osdbench: ")
    if case.check is not None and not case.check(d):
        return "silent", "data lost: " + line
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
