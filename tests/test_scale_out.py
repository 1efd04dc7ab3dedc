"""Scale-out: worker count, a real PostgreSQL server shared by two sweep processes (one killed -9),
submitit's local executor completing one grid, live progress, and the experiment-tracking loggers."""

import os
import signal
import subprocess
import time
from pathlib import Path

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from osdbench.plumbing.config import compose

from .conftest import TIMING_COLUMNS, TINY, _cli, _sweep_args


def _grid_points(url: str) -> list[tuple[int, int]]:
    names = optuna.get_all_study_names(url)
    assert len(names) == 1, names
    study = optuna.load_study(study_name=names[0], storage=url)
    return [(t.params["row"], t.params["seed"]) for t in study.get_trials(states=(TrialState.COMPLETE,))]


def _table(tmp) -> pd.DataFrame:
    return pd.read_csv(Path(tmp) / "reports" / "ckf_ratios_smoke.csv").drop(columns=TIMING_COLUMNS)


# ---- 1: cores ---------------------------------------------------------------------------------------------------
def test_auto_workers_is_one_per_core_capped_by_the_work_left(monkeypatch):
    from osdbench.jobs import sweep

    cfg = compose(["ablation=ckf_ratios", "profile=smoke"])
    assert cfg.n_workers == "auto"
    monkeypatch.setattr(sweep, "usable_cores", lambda: 6)
    assert sweep.resolve_workers(cfg, left=10) == 6 and sweep.resolve_workers(cfg, left=2) == 2
    assert sweep.resolve_workers(compose(["ablation=ckf_ratios", "n_workers=3"]), left=10) == 3
    assert sweep.resolve_workers(cfg, left=0) == 1


# ---- 2: PostgreSQL for real ---------------------------------------------------------------------------------------
@pytest.fixture
def postgres_url(tmp_path):
    pgserver = pytest.importorskip("pgserver", reason='a PostgreSQL server for tests: pip install -e ".[dev]"')
    pytest.importorskip("psycopg", reason='the PostgreSQL driver: pip install -e ".[postgres]"')
    server = pgserver.get_server(str(tmp_path / "pgdata"), cleanup_mode="stop")
    server.psql("CREATE DATABASE osdbench_sweeps;")
    yield server.get_uri("osdbench_sweeps")
    server.cleanup()


@pytest.mark.slow  # ~55 s: a PostgreSQL server and two sweeps (the sqlite kill -9 resume runs by default)
def test_two_sweep_processes_share_a_postgresql_study_through_a_kill_9(tmp_path, postgres_url,
                                                                       uninterrupted):
    """Two `osdbench sweep` processes against one PostgreSQL database, as two machines would; one is killed
    with -9 mid-trial and restarted. Every grid point completes exactly once; the table equals SQLite's."""
    args = _sweep_args(tmp_path, [f"storage='{postgres_url}'", "n_workers=1"])
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OSDBENCH_ORPHAN_S": "5"}
    a = subprocess.Popen(_cli(*args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                         start_new_session=True)
    time.sleep(1.0)
    b_log = open(tmp_path / "b.log", "w")
    b = subprocess.Popen(_cli(*args), stdout=b_log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    # kill b while it is training a trial (it holds a RUNNING trial of its own)
    deadline = time.time() + 300
    killed_mid_trial = False
    while time.time() < deadline and b.poll() is None:
        try:
            study = optuna.load_study(study_name=optuna.get_all_study_names(postgres_url)[0], storage=postgres_url)
            running = study.get_trials(states=(TrialState.RUNNING,))
            done = study.get_trials(states=(TrialState.COMPLETE,))
        except Exception:  # the schema may be being created right now
            time.sleep(0.3)
            continue
        if len(running) == 2 and done:  # both processes are inside a trial: one of them is b's
            os.killpg(b.pid, signal.SIGKILL)
            killed_mid_trial = True
            break
        time.sleep(0.05)
    b.wait()
    b_log.close()
    assert killed_mid_trial, "the second process never held a running trial: " + (tmp_path / "b.log").read_text()
    b2 = subprocess.run(_cli(*args), capture_output=True, text=True, env=env, timeout=900)
    out_a, _ = a.communicate(timeout=900)
    assert a.returncode == 0 or b2.returncode == 0, out_a + b2.stdout + b2.stderr
    points = _grid_points(postgres_url)
    assert sorted(points) == [(r, 0) for r in range(8)], points  # every grid point exactly once
    pd.testing.assert_frame_equal(_table(tmp_path), _table(uninterrupted))


def test_a_trial_killed_before_its_first_heartbeat_is_retried(tmp_path, monkeypatch):
    """Optuna's stale-trial rule needs one heartbeat; a worker killed between popping a trial and its first
    heartbeat would leave it RUNNING forever and the grid waiting."""
    from osdbench.jobs.sweep import fail_orphaned_trials, make_storage

    study = optuna.create_study(storage=make_storage(f"sqlite:///{tmp_path / 's.db'}"), study_name="g")
    study.enqueue_trial({"row": 3, "seed": 1})
    trial = study.ask()  # popped: RUNNING, and its worker "dies" here
    assert trial.params == {} and study.get_trials(states=(TrialState.RUNNING,))
    monkeypatch.setenv("OSDBENCH_ORPHAN_S", "0")
    time.sleep(0.05)
    assert fail_orphaned_trials(study) == 1
    assert [t.state for t in study.get_trials()] == [TrialState.FAIL, TrialState.WAITING]
    assert study.get_trials()[1].system_attrs["fixed_params"] == {"row": 3, "seed": 1}
    # a trial with a heartbeat is left to Optuna's own rule
    t2 = study.ask()
    study._storage.record_heartbeat(t2._trial_id)
    assert fail_orphaned_trials(study) == 0


def test_missing_postgres_driver_is_one_line(monkeypatch):
    from osdbench.jobs.sweep import _storage_error
    from osdbench.plumbing.config import ConfigError

    e = _storage_error("postgresql://u@h/db", ModuleNotFoundError("No module named 'psycopg2'"))
    assert isinstance(e, ConfigError) and '".[postgres]"' in str(e) and "\n" not in str(e)


# ---- 3: submitit ------------------------------------------------------------------------------------------------
@pytest.mark.slow  # ~70 s: two submitit jobs run the whole grid (the launcher's parameters are tested by default)
def test_local_submitit_jobs_complete_one_grid(tmp_path, uninterrupted):
    pytest.importorskip("submitit")
    out = subprocess.run(_cli(*_sweep_args(tmp_path, ["launcher=local", "launcher.workers=2"])),
                         capture_output=True, text=True, timeout=900, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stdout + out.stderr
    assert "submitted 2 local job(s)" in out.stdout
    url = f"sqlite:///{(tmp_path / 'runs' / 'sweeps.db').resolve()}"
    assert sorted(_grid_points(url)) == [(r, 0) for r in range(8)]
    pd.testing.assert_frame_equal(_table(tmp_path), _table(uninterrupted))
    status = subprocess.run(_cli(*_sweep_args(tmp_path, ["launcher=local"]), "--status"), capture_output=True,
                            text=True, timeout=120)
    assert status.returncode == 0 and "8/8 done, 0 running" in status.stdout, status.stdout + status.stderr


def test_slurm_executor_parameters_and_sqlite_warning(tmp_path, monkeypatch):
    submitit = pytest.importorskip("submitit")
    from osdbench.jobs import launch
    from osdbench.plumbing.config import ConfigError

    cfg = compose(["ablation=ckf_ratios", "launcher=slurm", "launcher.partition=gpu", "launcher.workers=8",
                   "launcher.timeout_min=30", f"runs_dir={tmp_path}"])
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(ConfigError, match="launcher=slurm needs SLURM's srun and sbatch on PATH"):
        launch.make_executor(cfg)
    # no SLURM here: stand-in srun and sbatch on PATH (never run), and submitit's own check of `srun` skipped
    tools = tmp_path / "bin"
    tools.mkdir()
    for tool in ("srun", "sbatch"):
        (tools / tool).write_text("#!/bin/sh\nexit 1\n")
        (tools / tool).chmod(0o755)
    monkeypatch.setenv("PATH", str(tools))
    monkeypatch.setattr(submitit.SlurmExecutor, "affinity", classmethod(lambda cls: 1))
    ex = launch.make_executor(cfg)
    params = ex._executor.parameters
    assert params["partition"] == "gpu" and params["time"] == 30 and params["array_parallelism"] == 8
    assert params["cpus_per_task"] == 1
    assert "shared filesystem" in launch.shared_storage_warning(cfg, "sqlite:///x.db")
    assert launch.shared_storage_warning(cfg, "postgresql://u@h/db") is None


# ---- 4: live progress ---------------------------------------------------------------------------------------------
def test_running_trials_report_epoch_and_step(tmp_path, smoke_cache):
    from osdbench.plumbing.progress import describe, eta_seconds, format_eta
    from osdbench.training.runner import run

    seen = []
    cfg = compose(TINY + [f"runs_dir={tmp_path}", f"cache_dir={smoke_cache}", "trainer.max_epochs=2"])
    run(cfg, progress=False, print_table=False, on_progress=seen.append)
    epochs = [p["epoch"] for p in seen if "epoch" in p]
    assert epochs and max(epochs) == 1 and all(p["max_epochs"] == 2 for p in seen if "epoch" in p)
    assert seen[-1] == {"phase": "evaluating"}
    # what the bar shows for a running trial, read back from a storage
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}")
    study.enqueue_trial({"row": 1, "seed": 2})
    trial = study.ask()
    trial.suggest_categorical("row", [0, 1])
    trial.suggest_categorical("seed", [2])
    trial.set_user_attr("progress", {"epoch": 1, "max_epochs": 4, "step": 13, "steps": 27})
    running = study.get_trials(states=(TrialState.RUNNING,))[0]
    assert describe(running, ["TRACE", "OSDCap"]) == "OSDCap s2: epoch 2/4, step 13/27"
    assert eta_seconds(study, [(1, 2)], 1) is None and format_eta(None) == "ETA ?"
    assert format_eta(3725) == "ETA 1h02m"


# ---- 5: experiment tracking ---------------------------------------------------------------------------------------
def test_tensorboard_logger_writes_events_tensorboard_reads(tmp_path, smoke_cache):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from osdbench.training.runner import run

    r = run(compose(TINY + [f"runs_dir={tmp_path}", f"cache_dir={smoke_cache}", "logger=tensorboard"]),
            progress=False, print_table=False)
    acc = EventAccumulator(str(tmp_path / r["name"] / "seed0" / "tensorboard"))
    acc.Reload()
    assert any(tag.startswith("train/loss") for tag in acc.Tags()["scalars"]), acc.Tags()


def test_mlflow_logger_writes_a_run_mlflow_reads(tmp_path, smoke_cache):
    pytest.importorskip("mlflow")
    from mlflow.tracking import MlflowClient

    from osdbench.training.runner import run

    r = run(compose(TINY + [f"runs_dir={tmp_path}", f"cache_dir={smoke_cache}", "logger=mlflow"]),
            progress=False, print_table=False)
    client = MlflowClient(tracking_uri=f"sqlite:///{(tmp_path / 'mlflow.db').resolve()}")
    exp = client.get_experiment_by_name(r["name"])
    runs = client.search_runs([exp.experiment_id])
    assert len(runs) == 1 and any(k.startswith("train/loss") for k in runs[0].data.metrics), runs[0].data.metrics


def _pop_all(url, queue):
    from osdbench.jobs.sweep import make_storage

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.load_study(study_name="race", storage=make_storage(url))
    got = []
    while (trial_id := study._pop_waiting_trial_id()) is not None:
        got.append(trial_id)
    queue.put(got)


def test_concurrent_workers_never_claim_one_queued_trial_twice(tmp_path):
    """Optuna claims a WAITING trial with SELECT ... FOR UPDATE, which SQLite ignores; without immediate
    transactions, 4 processes popping 200 queued trials claimed 223 (measured)."""
    import multiprocessing as mp

    from osdbench.jobs.sweep import make_storage

    url = f"sqlite:///{tmp_path / 'race.db'}"
    study = optuna.create_study(study_name="race", storage=make_storage(url))
    for i in range(200):
        study.enqueue_trial({"x": i})
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_pop_all, args=(url, queue)) for _ in range(4)]
    for p in procs:
        p.start()
    got = [t for _ in procs for t in queue.get(timeout=120)]
    for p in procs:
        p.join(timeout=30)
    assert len(got) == 200 and len(set(got)) == 200


def test_a_trial_between_its_row_and_seed_suggestions_is_not_a_grid_point(tmp_path):
    """Another process reads the study while a fresh trial has suggested "row" but not yet "seed"."""
    from osdbench.jobs.sweep import _trial_keys
    from osdbench.plumbing.progress import grid_params

    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}")
    trial = study.ask()
    trial.suggest_categorical("row", [0, 1])
    running = study.get_trials(states=(TrialState.RUNNING,))[0]
    assert grid_params(running) == {}
    assert _trial_keys(study, (TrialState.RUNNING,)) == {}
    trial.suggest_categorical("seed", [0])
    assert list(_trial_keys(study, (TrialState.RUNNING,))) == [(trial.params["row"], 0)]
