"""End-to-end: sweeps write the table, resume after kill -9 without rerunning trials, share work."""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from tests.conftest import TIMING_COLUMNS, TINY, _cli, _sweep_args


def _completed(tmp) -> list[tuple[int, int]]:
    url = f"sqlite:///{Path(tmp, 'runs', 'sweeps.db').resolve()}"
    if not Path(tmp, "runs", "sweeps.db").exists():
        return []
    names = optuna.get_all_study_names(url)
    if not names:
        return []
    study = optuna.load_study(study_name=names[0], storage=url)
    return [(t.params["row"], t.params["seed"]) for t in study.get_trials(states=(TrialState.COMPLETE,))]


def test_sweep_writes_table_4(uninterrupted):
    df = pd.read_csv(uninterrupted / "reports" / "ckf_ratios_smoke.csv")
    assert list(df["row"]) == ["TRACE", "cKF_kin_only", "cKF_100/1", "cKF_10/1", "cKF_1/1", "cKF_1/10",
                               "cKF_1/100", "OSDCap"]
    for m in ("mpjpe", "mpjpe_g", "mpjpe_pa", "pck", "grp", "accel"):
        assert np.isfinite(df[f"{m}_mean"]).all(), m
        assert df[f"paper_{m}"].notna().all()
    assert (df.loc[df.row == "TRACE", "n_params"] == 0).all() and (df.loc[df.row == "OSDCap", "n_params"] > 0).all()
    assert sorted(_completed(uninterrupted)) == [(r, 0) for r in range(8)]
    # values, not only names: the TRACE row is the observation itself, scored here by hand (numpy, the
    # test windows' frames 1..T-1, root-aligned, the 17 evaluation joints) ...
    trace = df.set_index("row").loc["TRACE"]
    assert np.isclose(trace["mpjpe_mean"], _observation_mpjpe(uninterrupted), rtol=1e-4)
    # ... and a kinematic Kalman filter smooths: lower acceleration error than the raw observation
    assert df.set_index("row").loc["cKF_kin_only", "accel_mean"] < trace["accel_mean"]
    # per kind of motion: every row on every kind of the test split, the kinds' windows adding up to the table's
    by = pd.read_csv(uninterrupted / "reports" / "ckf_ratios_smoke_by_kind.csv")
    assert set(by["row"]) == set(df["row"]) and by.groupby("row")["kind"].nunique().min() > 1
    trace_kinds = by[by.row == "TRACE"]
    weighted = (trace_kinds["mpjpe_mean"] * trace_kinds["windows"]).sum() / trace_kinds["windows"].sum()
    assert np.isclose(weighted, trace["mpjpe_mean"], rtol=1e-3)


def _observation_mpjpe(tmp) -> float:
    """MPJPE (mm) of the observation on the smoke test split, computed without osdbench's metrics."""
    import torch

    from osdbench.core.skeleton import EVAL_KEYPOINTS
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose
    from osdbench.simulators.kinematics import ForwardKinematics

    dm = MotionDataModule(compose(["ablation=ckf_ratios", *TINY, f"cache_dir={tmp}/cache"]))
    dm.setup()
    tens = dm.test_set.tensors
    with torch.no_grad():
        pred = ForwardKinematics()(tens["observation"].float()).numpy()[:, 1:, list(EVAL_KEYPOINTS)]
    gt = tens["keypoints"].numpy()[:, 1:, list(EVAL_KEYPOINTS)]
    pred, gt = pred - pred[:, :, :1], gt - gt[:, :, :1]  # root-aligned per frame
    per_window = np.linalg.norm(pred - gt, axis=-1).mean((1, 2))
    return float(per_window.mean() * 1000)


def test_report_renders(uninterrupted):
    out = subprocess.run(_cli("report", "ablation=ckf_ratios", *TINY, f"runs_dir={uninterrupted}/runs",
                              f"reports_dir={uninterrupted}/reports", f"cache_dir={uninterrupted}/cache"),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    md = (uninterrupted / "reports" / "ckf_ratios_smoke.md").read_text()
    assert "| cKF_1/1 |" in md and "**" in md and "(78.4)" in md  # paper value beside ours
    assert (uninterrupted / "reports" / "ckf_ratios_smoke.tex").read_text().startswith(r"\begin{table}")
    for png in ("ckf_ratios_smoke_bars.png", "ckf_ratios_smoke_trajectory.png", "ckf_ratios_smoke_kalman_gain.png"):
        assert (uninterrupted / "reports" / png).stat().st_size > 1000


def test_sweep_resumes_after_kill_9(tmp_path, uninterrupted):
    args = _sweep_args(tmp_path, cache=uninterrupted / "cache")  # the dataset built once, by the reference
    proc = subprocess.Popen(_cli(*args), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 600
    def poll():
        try:
            return len(_completed(tmp_path))
        except Exception:  # the sweep may be creating the database schema right now
            return 0

    time.sleep(3)
    while poll() < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = _completed(tmp_path)
    assert 3 <= len(before) < 8
    out = subprocess.run(_cli(*args), capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
    after = _completed(tmp_path)
    assert sorted(after) == [(r, 0) for r in range(8)]  # every grid point exactly once
    assert set(before) <= set(after)
    a = pd.read_csv(tmp_path / "reports" / "ckf_ratios_smoke.csv").drop(columns=TIMING_COLUMNS)
    b = pd.read_csv(uninterrupted / "reports" / "ckf_ratios_smoke.csv").drop(columns=TIMING_COLUMNS)
    pd.testing.assert_frame_equal(a, b)


def test_two_workers_share_one_study(uninterrupted):
    """The reference sweep ran with n_workers=2: every grid point completed once, none twice, none failed."""
    url = f"sqlite:///{Path(uninterrupted, 'runs', 'sweeps.db').resolve()}"
    (name,) = optuna.get_all_study_names(url)
    trials = optuna.load_study(study_name=name, storage=url).get_trials()
    assert sorted(_completed(uninterrupted)) == [(r, 0) for r in range(8)]
    assert not [t.number for t in trials if t.state == TrialState.FAIL]


def test_tune_ckf_ratio_writes_best_params(tmp_path):
    import yaml

    out = subprocess.run(_cli("tune", "study=ckf_ratio", "study.n_trials=2", *TINY, f"runs_dir={tmp_path}/runs",
                              f"reports_dir={tmp_path}/reports", f"cache_dir={tmp_path}/cache"),
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    best = yaml.safe_load((tmp_path / "reports" / "tune_ckf_ratio_smoke.yaml").read_text())
    assert 0.003 <= best["best_params"]["filter.ratio"] <= 300 and np.isfinite(best["best_value"])
    # the written best is the study's minimum over its completed trials, not just a value in range
    study = optuna.load_study(study_name=best["study"],
                              storage=f"sqlite:///{(tmp_path / 'runs' / 'sweeps.db').resolve()}")
    done = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(done) == 2 and done[0].params != done[1].params
    argmin = min(done, key=lambda tr: tr.value)
    assert best["best_value"] == pytest.approx(argmin.value) and best["best_params"] == pytest.approx(argmin.params)
    assert best["best_value"] < max(tr.value for tr in done) or done[0].value == done[1].value
    assert best["split"].startswith("validation subject")  # never the test split
    assert (tmp_path / "reports" / "tune_ckf_ratio_smoke.png").stat().st_size > 1000


def test_rows_can_carry_their_own_seeds():
    """parity.yaml gives its first and last steps 3 seeds and the others the sweep's seeds."""
    from osdbench.jobs.sweep import all_seeds, grid
    from osdbench.plumbing.config import compose

    cfg = compose(["ablation=parity"])
    g = grid(cfg)
    n_rows = len(cfg.ablation.rows)
    assert len(g) == n_rows + 4 * 2 and all_seeds(cfg) == [0, 1, 2]
    assert [s for r, s in g if r == 0] == [0, 1, 2] and [s for r, s in g if r == 2] == [0]
    assert len(grid(compose(["ablation=parity", "seeds=[5]"]))) == len(g)  # own seeds stay; the rest take 5


def test_a_table_swept_on_another_dataset_keeps_its_own_runs():
    """The default dataset's rows under ``<table>-default/``, another dataset's under ``<table>-default-<dataset>/``
    (a synthetic sweep of a table once replaced the real-motion sweep's checkpoints); the row and seed as given."""
    from osdbench.jobs.sweep import row_config
    from osdbench.plumbing.config import compose

    on_default = row_config(compose(["ablation=grounding"]), ["ablation=grounding"], 1, 2)
    on_synthetic = row_config(compose(["ablation=grounding", "dataset=synthetic"]),
                              ["ablation=grounding", "dataset=synthetic"], 1, 2)
    assert on_default.name == "grounding-default/OSDCap" and on_default.dataset.name == "cmu"
    assert on_synthetic.name == "grounding-default-synthetic/OSDCap" and on_synthetic.dataset.name == "synthetic"
    assert on_default.seed == on_synthetic.seed == 2
