"""Nothing lost, nothing silent: bad configs, lesser runs, bad frames, storage and filesystem faults each
give one clear line (and the right exit status), and never destroy or poison what exists."""

import errno
import multiprocessing as mp

import numpy as np
import pandas as pd
import pytest
import torch

from osdbench.cli import main
from osdbench.core import state
from osdbench.plumbing import outputs
from osdbench.plumbing.config import ConfigError, compose


# ---- 8, 1, 4, 5: one validation layer for the config ------------------------------------------------------
@pytest.mark.parametrize("override, key", [
    ("dataset.window=0", "dataset.window"), ("dataset.fps=0", "dataset.fps"), ("dataset.stride=0", "dataset.stride"),
    ("dataset.window=abc", "dataset.window"), ("filter=classical_kf filter.ratio=abc", "filter.ratio"),
    ("filter=classical_kf filter.ratio=nan", "filter.ratio"), ("filter=classical_kf filter.ratio=inf", "filter.ratio"),
    ("model.hidden=-4", "model.hidden"), ("seeds=abc", "seeds"), ("seeds=[]", "seeds"), ("seeds=[0,0]", "seeds"),
    ("trainer.lr=abc", "trainer.lr"), ("observation.burst_rate=-1", "observation.burst_rate"),
    ("observation.jitter=-1", "observation.jitter"), ("observation.jitter=nan", "observation.jitter"),
    ("device=tpu", "device"), ("filter=median filter.kernel=4", "filter.kernel"),
    ("n_workers=0", "n_workers"), ("n_workers=many", "n_workers"), ("threads=0", "threads"), ("logger=wandb", "logger"),
    ("launcher=slurm launcher.workers=0", "launcher.workers"), ("model.state_input=full", "model.state_input"),
    ("model.innovation=quat", "model.innovation"),
])
def test_bad_config_values_name_the_key_and_exit_2(override, key, capsys):
    assert main(["config", *override.split()]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"osdbench: error: config key '{key}'") and "expected" in err[0]


def test_every_problem_gets_its_own_line(capsys):
    assert main(["sweep", "ablation=ckf_ratios", "seeds=[]", "dataset.window=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("osdbench: error: config key") for line in err)


def test_profiles_keep_a_real_datasets_splits():
    cfg = compose(["dataset=h36m", "profile=smoke"])
    assert list(cfg.dataset.test_subjects) == ["S9", "S11"]
    assert list(compose(["profile=smoke"]).dataset.test_subjects) == [2]  # the smoke profile's synthetic data
    assert list(compose(["dataset=synthetic"]).dataset.test_subjects) == [6, 7]
    # the default: cmu's test subjects (issue 54's split, tools/split_search.py)
    assert list(compose([]).dataset.test_subjects) == ["127", "131", "5", "94", "acrnn-martial"]


# ---- 1, 3, 9: outputs are never destroyed ------------------------------------------------------------------
def test_an_empty_table_never_replaces_a_result(tmp_path):
    path = tmp_path / "t.csv"
    outputs.write_table(pd.DataFrame({"a": [1.0]}), path, index=False)
    with pytest.raises(outputs.OutputError, match="refusing to replace it with an empty table"):
        outputs.write_table(pd.DataFrame({"a": []}), path, index=False)
    assert pd.read_csv(path)["a"].tolist() == [1.0]


@pytest.mark.parametrize("code, message", [(errno.ENOSPC, "no space left"), (errno.EROFS, "not writable")])
def test_filesystem_faults_name_the_path_and_leave_nothing(tmp_path, code, message):
    path = tmp_path / "r.md"
    path.write_text("old")

    def failing(tmp):
        tmp.write_text("half")
        raise OSError(code, "simulated")

    with pytest.raises(outputs.OutputError, match=f"{path}: {message}"):
        outputs.atomic_write(path, failing)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["r.md"]


def test_lesser_runs_write_suffixed_files():
    from osdbench.plumbing.outputs import csv_suffix

    assert csv_suffix(compose(["profile=smoke"])) == "_smoke"  # its own dataset (synthetic) is not named
    assert csv_suffix(compose(["profile=smoke", "dataset=cmu"])) == "_cmu_smoke"
    assert csv_suffix(compose([])) == ""
    assert csv_suffix(compose(["dataset=synthetic"])) == "_synthetic"
    assert csv_suffix(compose(["eval_dataset=synthetic"])) == "_eval-synthetic"


# ---- 2: the online tracker survives bad frames -------------------------------------------------------------
def test_eager_tracker_runs_in_inference_mode_and_training_still_works_after_it(smoke_windows):
    """The eager tracker steps under inference mode (``compiled`` false unless ``compile=true``); the
    constants cached on its way (FK plans, triangle indices, converted constants, folded weights) are
    ordinary tensors, so autograd through the same system afterwards still works."""
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker
    from osdbench.simulators import kinematics
    from osdbench.speed import symmetric_fold

    assert OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "compile=true"])).compiled
    kinematics._PLANS.clear()
    symmetric_fold._INDICES.clear()
    state._CONVERTED.clear()
    torch.manual_seed(0)
    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias",
                                "model.feed_mass_matrix=true"]))
    assert not system.compiled
    tracker = OnlineTracker(system)
    poses = [tracker.step(smoke_windows[0, t]) for t in range(4)]
    assert torch.is_inference(tracker.ls.q)  # the loop ran in inference mode ...
    assert not torch.is_inference(poses[-1])  # ... and the caller got a normal tensor it may edit
    system.train()
    out = system.rollout(smoke_windows[:2, :6])
    (out["q"].square().sum() + out["qdd"].square().sum()).backward()
    grads = [p.grad for p in system.parameters() if p.requires_grad]
    assert any(g is not None and g.abs().sum() > 0 for g in grads)
    assert all(torch.isfinite(g).all() for g in grads if g is not None)



@pytest.mark.parametrize("filt, dyn", [("kalmannet", "pd_inertia_bias"), ("classical_kf", "pd_inertia_bias"),
                                       ("kin_only_kf", "none")])
def test_tracker_treats_bad_frames_as_missing(filt, dyn):
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker

    tracker = OnlineTracker(OSDSystem.from_config(compose(["profile=smoke", f"filter={filt}", f"dynamics={dyn}"])))
    rng = np.random.default_rng(0)
    base = state.identity_q(1, dtype=torch.float32)[0]
    base[2] = 0.9
    kinds = ["nan", "inf", "zero_quat", "huge_quat", "1e30", "angle_1e4", "root_1000m", "numpy64", "good"]
    for t in range(40):
        kind = "nan" if t == 0 else kinds[rng.integers(len(kinds))]  # the very first frame bad too
        x = base.clone() + 0.01 * torch.randn(67)
        x = state.normalize_root_quat(x)
        if kind == "nan":
            x[rng.integers(67)] = float("nan")
        elif kind == "inf":
            x[rng.integers(67)] = float("inf")
        elif kind == "zero_quat":
            x[state.ROOT_QUAT_XYZ], x[state.ROOT_QUAT_W] = 0.0, 0.0
        elif kind == "huge_quat":
            x[state.ROOT_QUAT_W] = 40.0
        elif kind == "1e30":  # absurd but finite
            x[6 + rng.integers(60)] = 1e30
        elif kind == "angle_1e4":
            x[6 + rng.integers(60)] = 1e4
        elif kind == "root_1000m":
            x[0] = 1000.0
        frame = x.numpy().astype(np.float64) if kind == "numpy64" else x
        pose, valid = tracker.step(frame, return_valid=True)
        assert torch.isfinite(pose).all(), (t, kind)
        assert bool(valid) == (kind in ("numpy64", "good")), (t, kind)
    with pytest.raises(ValueError, match=r"expected shape \(67,\) or \(B, 67\).*got \(68,\)"):
        tracker.step(torch.zeros(68))
    with pytest.raises(ValueError, match="batch size changed from 1 to 2"):
        tracker.step(torch.zeros(2, 67))
    tracker.reset()
    assert tracker.step(base[None].repeat(2, 1)).shape == (2, 67)


@pytest.mark.parametrize("bad", ["1e30", "angle_1e4", "root_1000m"])
def test_an_absurd_finite_frame_is_exactly_a_missing_one(bad, smoke_windows):
    """A frame outside the physical ranges (osdbench.core.state.Plausibility) changes nothing but that it is
    missing: every later output equals the run where the frame was NaN (held, no Kalman update)."""
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker

    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias"]))
    frames = smoke_windows[0, :30].clone()
    absurd = frames.clone()
    absurd[10, {"1e30": 9, "angle_1e4": 20, "root_1000m": 0}[bad]] = {"1e30": 1e30, "angle_1e4": 1e4,
                                                                     "root_1000m": 1000.0}[bad]
    missing = frames.clone()
    missing[10, 0] = float("nan")
    runs = []
    for seq in (absurd, missing):
        tracker = OnlineTracker(system)
        runs.append(torch.stack([tracker.step(seq[t]) for t in range(len(seq))]))
        assert not tracker.step(seq[10], return_valid=True)[1]
    assert torch.isfinite(runs[0]).all() and torch.equal(runs[0], runs[1])
    # and a plausible frame there is not the same as a missing one (the test can fail)
    tracker = OnlineTracker(system)
    clean = torch.stack([tracker.step(frames[t]) for t in range(len(frames))])
    assert not torch.equal(clean[11:], runs[1][11:])


def test_plausibility_ranges_come_from_the_config():
    from osdbench.plumbing.config import root_section

    ok = state.Plausibility.from_config(compose(["plausibility.root_radius=5"]).plausibility)
    q = state.identity_q(3)
    q[1, 0], q[2, 0] = 4.9, 5.1
    assert ok(q).tolist() == [True, True, False]
    assert state.Plausibility.from_config(root_section("plausibility")).root_radius == 100.0
    with pytest.raises(ConfigError, match="plausibility.quat_norm_min"):
        compose(["plausibility.quat_norm_min=2"])


# ---- 9, 7: storage faults and races --------------------------------------------------------------------------
def test_storage_faults_are_one_line(tmp_path, capsys):
    bad = tmp_path / "sweeps.db"
    bad.write_bytes(b"this is not a database" * 100)
    base = ["sweep", "ablation=ckf_ratios", "profile=smoke", f"runs_dir={tmp_path}", f"reports_dir={tmp_path}/r",
            "--no-progress"]
    assert main(base) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a SQLite database (corrupt?)" in err[0] and str(bad) in err[0]
    assert main(base + ["storage=mysqlx://nowhere/db"]) == 2
    assert "unknown database URL" in capsys.readouterr().err


def _create(url, q):
    from osdbench.jobs.sweep import make_storage

    try:
        make_storage(url)
        q.put("ok")
    except Exception as e:  # noqa: BLE001
        q.put(repr(e))


def test_two_processes_create_a_new_storage_at_once(tmp_path):
    ctx = mp.get_context("spawn")
    for i in range(2):
        url = f"sqlite:///{tmp_path / f'new{i}.db'}"
        q = ctx.Queue()
        procs = [ctx.Process(target=_create, args=(url, q)) for _ in range(2)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(120)
        assert sorted(q.get(timeout=5) for _ in procs) == ["ok", "ok"]


# ---- 13, 6: study identity -----------------------------------------------------------------------------------
def test_overrides_that_change_nothing_keep_the_sweep_study():
    from osdbench.jobs.sweep import study_name

    cfg = compose(["ablation=ckf_ratios", "profile=smoke"])
    a = study_name(cfg, ["ablation=ckf_ratios", "profile=smoke"])
    b = study_name(cfg, ["ablation=ckf_ratios", "profile=smoke", "device=cpu", "reports_dir=x", "compile=true"])
    c = study_name(cfg, ["ablation=ckf_ratios", "profile=smoke", "trainer.lr=0.001"])
    assert a == b != c


def test_a_table_that_gained_or_changed_a_row_gets_a_new_study_and_an_unchanged_one_keeps_it():
    """An Optuna grid cannot grow (resuming with a row added raised 'CategoricalDistribution does not support
    dynamic value space'): the study's name holds the table's rows, their overrides and seeds."""
    from omegaconf import OmegaConf

    from osdbench.jobs.sweep import study_name

    cfg = compose(["ablation=ckf_ratios", "profile=smoke"])
    ov = ["ablation=ckf_ratios", "profile=smoke"]
    same = compose(["ablation=ckf_ratios", "profile=smoke"])
    grown = compose(["ablation=ckf_ratios", "profile=smoke"])
    OmegaConf.update(grown, "ablation.rows", [*grown.ablation.rows, {"name": "new", "overrides": ["filter=none"]}])
    changed = compose(["ablation=ckf_ratios", "profile=smoke"])
    changed.ablation.rows[1].overrides = ["filter=median", "dynamics=none"]
    reseeded = compose(["ablation=ckf_ratios", "profile=smoke", "seeds=[0,1]"])
    names = [study_name(c, ov) for c in (cfg, same, grown, changed, reseeded)]
    assert names[0] == names[1] and len(set(names[1:])) == 4


def test_tune_user_overrides_win_and_name_the_study():
    from osdbench.jobs.tune import study_identity

    ov = ["study=ckf_ratio", "profile=smoke", "dynamics=pd"]
    cfg = compose(ov)
    base, study_base, name = study_identity(cfg, ov)
    assert "dynamics=pd" in base and "dynamics=pd_inertia_bias" not in study_base
    assert "filter=classical_kf" in study_base
    assert name != study_identity(compose(ov[:2]), ov[:2])[2]


# ---- 10: Ctrl-C -------------------------------------------------------------------------------------------------
def test_ctrl_c_during_training_says_how_to_resume(tmp_path, monkeypatch, capsys):
    import lightning as L
    from lightning.pytorch.trainer.states import TrainerStatus

    def interrupted_fit(self, *a, **k):  # what Lightning does on Ctrl-C: mark the state, then sys.exit(1)
        self.state.status = TrainerStatus.INTERRUPTED
        raise SystemExit(1)

    monkeypatch.setattr(L.Trainer, "fit", interrupted_fit)
    rc = main(["run", "profile=smoke", "filter=classical_kf", f"runs_dir={tmp_path}", f"cache_dir={tmp_path}/c"])
    assert rc == 130 and "interrupted" in capsys.readouterr().err


# ---- 11, 14: reports and caches that cannot be trusted ------------------------------------------------------
def test_report_checks_its_csv(tmp_path, capsys):
    rep = tmp_path / "reports"
    rep.mkdir()
    args = ["report", "ablation=ckf_ratios", f"reports_dir={rep}", "+plots=false"]
    (rep / "ckf_ratios.csv").write_text("")
    assert main(args) == 1 and f"{rep / 'ckf_ratios.csv'}: empty file" in capsys.readouterr().err
    (rep / "ckf_ratios.csv").write_text("row,mpjpe_mean\nTRACE,1.0\n")
    assert main(args) == 1 and "column 'seeds' missing" in capsys.readouterr().err
    pd.DataFrame({"row": ["TRACE", "cKF_kin_only"], "seeds": ["0", "0"], "n_params": [0, 0], "dataset": "synthetic",
                  "profile": "default", "git_commit": "x", "mpjpe_mean": [1.0, np.nan],
                  "mpjpe_std": [0.0, np.nan]}).to_csv(rep / "ckf_ratios.csv", index=False)
    assert main(args) == 0
    assert "| cKF_kin_only | - | n/a (" in (rep / "ckf_ratios.md").read_text()


def test_damaged_cache_and_meta_say_how_to_fix(tmp_path):
    from osdbench.data.datasets import cache_path, load_dataset
    from osdbench.data.schema import DataError, Sequence, save_sequences

    cfg = compose(["profile=smoke", f"cache_dir={tmp_path}"])
    path = cache_path(cfg)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"garbage")
    with pytest.raises(DataError, match=r"rebuild it with \+rebuild=true"):
        load_dataset(cfg)
    q = state.identity_q(3, dtype=torch.float64).numpy()
    save_sequences(tmp_path / "s.npz", [Sequence(q, np.zeros((3, 26, 3)), q, np.zeros((3, 2)), 25.0, {})])
    z = dict(np.load(tmp_path / "s.npz"))
    z["meta"] = np.array("{not json")
    np.savez(tmp_path / "bad.npz", **z)
    from osdbench.data.schema import load_sequences

    with pytest.raises(DataError, match=r"bad.npz: field 'meta': not valid JSON"):
        load_sequences(tmp_path / "bad.npz")
    with pytest.raises(ConfigError):
        compose(["seeds=[1,1]"])


def test_an_all_digit_commit_keeps_its_leading_zero(tmp_path):
    """A short hash like 0266380 must not be read as the number 266380 (the tables name the commit)."""
    from osdbench.jobs.report import read_table

    csv = tmp_path / "t.csv"
    csv.write_text("row,seeds,n_params,dataset,profile,git_commit,mpjpe_mean,mpjpe_std\n"
                   "OSDCap,0 1 2,10,synthetic,default,0266380,45.7,0.1\n")
    assert read_table(csv)["git_commit"].iloc[0] == "0266380"


def test_a_non_numeric_metric_cell_is_named(tmp_path):
    from osdbench.jobs.report import read_table

    csv = tmp_path / "t.csv"
    csv.write_text("row,seeds,n_params,dataset,profile,git_commit,mpjpe_mean,mpjpe_std\n"
                   "OSDCap,0 1 2,10,synthetic,default,0266380,n/a?,0.1\n")
    with pytest.raises(ValueError, match=r"t.csv: column 'mpjpe_mean', row 'OSDCap': 'n/a\?' is not a number"):
        read_table(csv)


def test_sweep_status_creates_no_storage(tmp_path, capsys):
    args = ["sweep", "ablation=ckf_ratios", "profile=smoke", f"runs_dir={tmp_path / 'runs'}", "--status"]
    assert main(args) == 1 and "not started (no storage at" in capsys.readouterr().out
    assert main(args[:-1] + [f"storage=sqlite:///{tmp_path / 'elsewhere' / 's.db'}", "--status"]) == 1
    assert not (tmp_path / "runs").exists() and not (tmp_path / "elsewhere").exists()


def test_sweep_refuses_an_unwritable_reports_dir_before_training(tmp_path, capsys):
    (tmp_path / "blocker").write_text("")
    assert main(["sweep", "ablation=ckf_ratios", "profile=smoke", f"runs_dir={tmp_path / 'runs'}",
                 f"reports_dir={tmp_path / 'blocker' / 'reports'}", "--no-progress"]) == 1
    assert "a file stands where a folder is needed" in capsys.readouterr().err
    assert not (tmp_path / "runs" / "trained").exists()
