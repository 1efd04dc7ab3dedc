"""``osdbench sweep ablation=X``: every (row, seed) of a paper table as a trial of one Optuna study.

* The study lives in an RDB storage: ``sqlite:///<runs_dir>/sweeps.db`` by default, ``storage=postgresql://…``
  to share one sweep across machines. Its name encodes ablation, dataset, profile and the extra overrides.
* The grid (rows x seeds) is enqueued once; workers pop WAITING trials atomically, so N workers (processes
  via ``n_workers=N``, or machines running the same command) split the work.
* The study name includes the code version (commit, plus a hash of uncommitted changes): results of
  older code are never reported as this code's. Completed trials are never rerun. A killed worker leaves
  its trial RUNNING; its heartbeat stops, Optuna
  marks it FAILED after the grace period and ``RetryHeartbeatStaleTrialCallback`` re-enqueues it, so running the
  same command again finishes the remaining trials (``kill -9`` included).
* When the grid is complete, ``reports/<ablation>.csv`` is written from the stored trials (pandas).
"""

from __future__ import annotations

import ctypes
import datetime
import hashlib
import json
import logging
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import optuna
from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from osdbench.plumbing.config import compose
from osdbench.plumbing.outputs import run_group

log = logging.getLogger("osdbench.jobs.sweep")
HEARTBEAT_S = 2
GRACE_S = 6


def storage_url(cfg, create: bool = True) -> str:
    """The sweeps' Optuna storage: ``storage=`` or ``runs/sweeps.db`` (its folder created unless ``create``
    is false, e.g. for ``--status``, which must not make an empty database)."""
    if cfg.get("storage"):
        return str(cfg.storage)
    if create:
        Path(cfg.runs_dir).mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{Path(cfg.runs_dir).resolve() / 'sweeps.db'}"


def _storage_error(url: str, e: Exception) -> Exception:
    """One line for a storage fault: the URL or file, what is wrong, the fix."""
    from osdbench.plumbing.config import ConfigError
    from osdbench.plumbing.outputs import OutputError

    msg = str(e).splitlines()[0] if str(e) else type(e).__name__
    scheme = url.split(":", 1)[0]
    where = url[len("sqlite:///"):] if url.startswith("sqlite:///") else url
    if isinstance(e, ModuleNotFoundError) or "No module named" in msg or "Failed to import DB access" in msg:
        return ConfigError(f"storage={url}: the database driver is not installed ({msg}); for PostgreSQL run "
                           "pip install -e \".[postgres]\" (or pip install \"psycopg[binary]\")")
    if "Can't load plugin" in msg or "Could not parse" in msg:
        return ConfigError(f"storage={url}: unknown database URL (scheme {scheme!r}); use sqlite:///path/to/file.db "
                           "or postgresql://user:password@host/database")
    if "file is not a database" in msg or "malformed" in msg:
        return OutputError(f"{where}: not a SQLite database (corrupt?); move it away to start new sweeps, or pass "
                           "storage=sqlite:///another.db")
    if "locked" in msg:
        return OutputError(f"{where}: the database is locked by another process for too long; wait for it or "
                           "stop it, then run the same command again")
    if "readonly" in msg or "unable to open" in msg:
        return OutputError(f"{where}: cannot open the sweep database for writing ({msg}); make runs_dir writable or "
                           "pass runs_dir=... / storage=...")
    return OutputError(f"storage={url}: {msg}")


def _immediate_transactions(engine) -> None:
    """SQLite transactions that take the write lock when they begin (``BEGIN IMMEDIATE``).

    Optuna claims a WAITING trial by reading its state and writing RUNNING in one transaction, relying on
    ``SELECT ... FOR UPDATE``, which SQLite ignores: under pysqlite's deferred transactions two processes
    both read WAITING and both claim the trial (measured: 4 processes popping 200 queued trials got 223),
    and two workers then train the same row into the same run folder. With the lock taken at BEGIN the
    read-then-write is serialised. (SQLAlchemy's documented recipe for pysqlite transactions; PostgreSQL
    honours FOR UPDATE and needs nothing.)"""
    from sqlalchemy import event

    @event.listens_for(engine, "connect")
    def _no_implicit_begin(dbapi_connection, record):
        dbapi_connection.isolation_level = None  # SQLAlchemy's "begin" event below emits BEGIN itself

    @event.listens_for(engine, "begin")
    def _begin_immediate(connection):
        connection.exec_driver_sql("BEGIN IMMEDIATE")

    engine.dispose()  # connections opened while creating the schema predate the listeners


def make_storage(url: str) -> RDBStorage:
    """The Optuna RDB storage; creating its tables races safely with other processes doing the same."""
    from sqlalchemy.exc import SQLAlchemyError

    kw = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    for attempt in range(5):
        try:
            storage = RDBStorage(url, engine_kwargs=kw, heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S,
                                 heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=3))
            if url.startswith("sqlite"):
                _immediate_transactions(storage.engine)
            return storage
        except (SQLAlchemyError, ImportError, ValueError) as e:
            racing = ("already exists", "UNIQUE constraint failed", "duplicate key")
            if any(r in str(e) for r in racing) and attempt < 4:  # another process created the schema meanwhile
                time.sleep(0.2 * (attempt + 1))
                continue
            raise _storage_error(url, e) from None
    raise AssertionError("unreachable")


#: overrides that change where or how fast results are made, never the results: not part of a study's identity
NOT_IDENTITY = ("ablation=", "n_workers=", "storage=", "device=", "reports_dir=", "runs_dir=", "cache_dir=",
                "compile=", "plots=", "launcher=", "launcher.", "logger=", "threads=")


def _extra_overrides(overrides: list[str]) -> list[str]:
    return sorted(o for o in overrides if not o.lstrip("+~").startswith(NOT_IDENTITY))


def study_name(cfg, overrides: list[str]) -> str:
    """``<ablation>-<dataset>-<profile>-<tag>``; the tag hashes the extra overrides, the code version
    (:func:`osdbench.training.runner.code_version`) and the table's grid (each row's name, overrides and
    seeds): after a code change the same command starts a new study instead of reporting trials that older
    code made, and a table that gained or changed a row starts one too (an Optuna grid cannot grow; the rows
    trained before are still reused from ``runs/trained``)."""
    from omegaconf import OmegaConf

    from osdbench.training.runner import code_version

    extra = _extra_overrides(overrides)
    rows = [[str(r.name), OmegaConf.to_container(r.get("overrides", [])), row_seeds(cfg, i)]
            for i, r in enumerate(cfg.ablation.rows)]
    tag = hashlib.sha256(json.dumps([extra, code_version(), rows]).encode()).hexdigest()[:8]
    return f"{cfg.ablation.name}-{cfg.dataset.name}-{cfg.get('profile_name', 'default')}-{tag}"


def row_seeds(cfg, row: int) -> list[int]:
    """The seeds of one ablation row: its own ``seeds`` list when the ablation gives one, else ``seeds``."""
    own = cfg.ablation.rows[row].get("seeds")
    return [int(s) for s in (own if own else cfg.seeds)]


def all_seeds(cfg) -> list[int]:
    return sorted({s for r in range(len(cfg.ablation.rows)) for s in row_seeds(cfg, r)})


def grid(cfg) -> list[tuple[int, int]]:
    return [(r, s) for r in range(len(cfg.ablation.rows)) for s in row_seeds(cfg, r)]


def _key(params: dict) -> tuple[int, int]:
    return int(params["row"]), int(params["seed"])


def _trial_keys(study, states) -> dict[tuple[int, int], list]:
    out: dict = {}
    from osdbench.plumbing.progress import grid_params

    for t in study.get_trials(deepcopy=False, states=states):
        params = grid_params(t)
        if params:
            out.setdefault(_key(params), []).append(t)
    return out


def ensure_grid(study, cfg) -> int:
    """Enqueue the grid points that are neither complete nor pending. Returns how many were enqueued."""
    present = _trial_keys(study, (TrialState.COMPLETE, TrialState.WAITING, TrialState.RUNNING))
    n = 0
    for row, seed in grid(cfg):
        if (row, seed) not in present:
            study.enqueue_trial({"row": row, "seed": seed}, skip_if_exists=False)
            n += 1
    return n


def row_config(cfg, overrides: list[str], row: int, seed: int):
    r = cfg.ablation.rows[row]
    name = f"{run_group(cfg)}/{slug(r.name)}"
    base = [o for o in overrides if not o.startswith(("n_workers=", "storage=", "launcher=", "launcher."))]
    return compose(base + list(r.overrides) + [f"seed={seed}", f"name={name}"])


def slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text).strip("_")


def objective_factory(cfg, overrides):
    from osdbench.training.runner import run

    def objective(trial: optuna.Trial) -> float:
        row = trial.suggest_categorical("row", list(range(len(cfg.ablation.rows))))
        seed = trial.suggest_categorical("seed", all_seeds(cfg))
        done = _trial_keys(trial.study, (TrialState.COMPLETE,)).get((row, seed))
        if done:  # another worker finished this grid point while we were starting: never run it twice
            raise optuna.TrialPruned(f"grid point {(row, seed)} already complete (trial {done[0].number})")
        # two queued copies of one point (a heartbeat retry racing a restarted sweep's enqueue) can be popped by
        # two workers: both are RUNNING when they get here, and only the one that started first (then the lower
        # number) runs it; a stale first one is failed by its heartbeat and retried later
        running = _trial_keys(trial.study, (TrialState.RUNNING,)).get((row, seed), [])
        me = (trial.datetime_start, trial.number)  # a RUNNING trial always has its start time
        first = [t.number for t in running if t.number != trial.number and (t.datetime_start, t.number) < me]
        if first:
            raise optuna.TrialPruned(f"grid point {(row, seed)} is being run by trial {first[0]}")
        rcfg = row_config(cfg, overrides, row, seed)
        result = run(rcfg, progress=False, print_table=False,
                     on_progress=lambda p: trial.set_user_attr("progress", p))
        trial.set_user_attr("result", json.dumps(result))
        trial.set_user_attr("row_name", str(cfg.ablation.rows[row].name))
        return float(result["metrics"]["mpjpe"]["mean"])

    return objective


def load_study(cfg, overrides):
    """The sweep's study (created on first use)."""
    storage = make_storage(storage_url(cfg))
    name = study_name(cfg, overrides)
    rows = list(range(len(cfg.ablation.rows)))
    sampler = optuna.samplers.GridSampler({"row": rows, "seed": all_seeds(cfg)}, seed=0)
    return optuna.create_study(study_name=name, storage=storage, sampler=sampler, direction="minimize",
                               load_if_exists=True)


#: a live trial records its first heartbeat within milliseconds of being popped; one without any heartbeat
#: this long after its start lost its worker in between (Optuna's fail_stale_trials skips such trials)
ORPHAN_S = 60


def fail_orphaned_trials(study) -> int:
    """Fail and re-enqueue RUNNING trials that never recorded a heartbeat and started over ``ORPHAN_S`` ago
    (their worker was killed between popping the trial and its first heartbeat; without this the grid
    would wait for them forever). Returns how many. Reads Optuna's heartbeat table (RDB storages only)."""

    storage = study._storage
    storage = getattr(storage, "_backend", storage)  # a cached storage wraps the RDB one
    if not isinstance(storage, RDBStorage):
        return 0
    from optuna.storages._rdb import models

    wait_s = float(os.environ.get("OSDBENCH_ORPHAN_S", ORPHAN_S))  # tests shorten it
    cutoff = datetime.datetime.now() - datetime.timedelta(seconds=wait_s)
    session = storage.scoped_session()
    try:
        beaten = {tid for (tid,) in session.query(models.TrialHeartbeatModel.trial_id)}
        orphans = [t for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
                   if t._trial_id not in beaten and t.datetime_start is not None and t.datetime_start < cutoff]
    finally:
        session.close()
    retry = RetryHeartbeatStaleTrialCallback(max_retry=3)
    for t in orphans:
        if storage.set_trial_state_values(t._trial_id, TrialState.FAIL):
            retry(study, storage.get_trial(t._trial_id))
            log.warning("trial %d never sent a heartbeat (its worker died as it started): failed and re-queued",
                        t.number)
    return len(orphans)


def worker(overrides: list[str], quiet: bool = True) -> None:
    """Pop and run WAITING trials until the grid is complete (waits for other workers' trials)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING if quiet else optuna.logging.INFO)
    logging.getLogger("osdbench").setLevel(logging.WARNING)
    from osdbench.training.runner import git_commit

    git_commit()  # pin the commit this worker runs before any row starts
    cfg = compose(overrides)
    study = load_study(cfg, overrides)
    objective = objective_factory(cfg, overrides)
    total = len(grid(cfg))
    while True:
        with warnings.catch_warnings():  # experimental API since Optuna 2.9, stable in practice
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)  # killed workers' trials -> FAILED -> re-enqueued
        fail_orphaned_trials(study)
        waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
        complete = _trial_keys(study, (TrialState.COMPLETE,))
        if len(complete) >= total:
            return
        if waiting:
            study.optimize(objective, n_trials=1, catch=())
            continue
        if not study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            return  # nothing queued or running but incomplete: retries exhausted; main() reports it
        time.sleep(HEARTBEAT_S)  # other workers' trials are running (or a killed one awaits its grace)


def single_thread() -> None:
    """One torch (and OpenMP / MKL) thread in this process: a sweep runs one worker per core, and this
    loop's small per-frame ops gain nothing from a second thread while two would oversubscribe the cores."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import torch

    torch.set_num_threads(1)


def die_with_parent() -> None:
    """Linux: this worker process is killed when the sweep that spawned it dies (``kill -9`` of the sweep
    included), so no orphaned worker trains on; its running trial is retried when the sweep is resumed."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: workers finish their trial and then find the grid done
        return
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)


def _worker_entry(overrides, failures=None):
    # Ctrl-C reaches the whole process group: the parent says how to resume and exits, and the workers die
    # with it (PR_SET_PDEATHSIG) without a traceback each; their running trial is retried on resume. (They
    # start with SIGINT ignored already, by :func:`main`; this keeps it so for any other caller.)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    single_thread()
    try:
        worker(overrides)
    except KeyboardInterrupt:
        sys.exit(130)
    except Exception as e:  # noqa: BLE001 - the sweep that started this worker reports it, in one line
        if failures is None:
            raise
        from osdbench.plumbing.errors import one_line

        failures.put(str(e) if isinstance(e, ValueError) else one_line(e))
        sys.exit(1)


def worker_job(overrides: list[str]) -> int:
    """What a launcher job runs (``osdbench/jobs/launch.py``): one single-threaded worker; the job that finds
    the grid complete writes the table. Returns how many grid points are complete."""
    single_thread()
    worker(overrides)
    cfg = compose(overrides)
    study = load_study(cfg, overrides)
    done, _, _ = progress_counts(study, cfg)
    if done == len(grid(cfg)):
        _finish(cfg, study)
    return done


def usable_cores() -> int:

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def resolve_workers(cfg, left: int) -> int:
    """``n_workers``: an integer, or ``auto`` = one worker per usable core; never more than the grid
    points left to run (at least 1)."""
    n = cfg.n_workers
    n = usable_cores() if str(n) == "auto" else int(n)
    return max(1, min(n, max(1, left)))


def progress_counts(study, cfg) -> tuple[int, int, int]:
    total = len(grid(cfg))
    done = len(_trial_keys(study, (TrialState.COMPLETE,)))
    running = len(_trial_keys(study, (TrialState.RUNNING,)))
    return done, running, total - done - running


class ProgressBar:
    """The sweep's bar: completed trials, and for each running trial its row, seed, epoch and step (from the
    storage, so workers in other processes or on other machines show too), and an ETA."""

    def __init__(self, study, cfg, workers: int, enabled: bool):
        from tqdm import tqdm

        self.study, self.cfg, self.workers = study, cfg, workers
        self.rows = [str(r.name) for r in cfg.ablation.rows]
        done, _, _ = progress_counts(study, cfg)
        self.bar = tqdm(total=len(grid(cfg)), initial=done, desc=cfg.ablation.name, disable=not enabled,
                        unit="trial", dynamic_ncols=True)

    def update(self) -> None:
        from osdbench.plumbing.progress import describe, eta_seconds, format_eta

        if self.bar.disable:
            return
        d, r, left = progress_counts(self.study, self.cfg)
        running = [describe(t, self.rows) for t in self.study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))]
        eta = format_eta(eta_seconds(self.study, grid(self.cfg), self.workers))
        self.bar.n = d
        self.bar.set_postfix_str(f"running {r}" + (f" [{'; '.join(running)}]" if running else "")
                                 + f", left {left}, {eta}")
        self.bar.refresh()

    def close(self) -> None:
        self.update()
        self.bar.close()


def status(overrides: list[str]) -> int:
    """``osdbench sweep ablation=X ... --status``: the grid's progress from the storage; starts nothing."""
    from osdbench.plumbing.progress import describe, eta_seconds, format_eta

    cfg = compose(overrides)
    url = storage_url(cfg, create=False)
    if url.startswith("sqlite:///") and not Path(url[len("sqlite:///"):]).exists():
        print(f"sweep {study_name(cfg, overrides)}: not started (no storage at {url[len('sqlite:///'):]})")
        return 1
    storage = make_storage(url)
    name = study_name(cfg, overrides)
    if name not in optuna.get_all_study_names(storage):
        print(f"sweep {name}: not started (storage {storage_url(cfg)})")
        return 1
    study = optuna.load_study(study_name=name, storage=storage)
    d, r, waiting = progress_counts(study, cfg)
    failed = len(study.get_trials(deepcopy=False, states=(TrialState.FAIL,)))
    total = len(grid(cfg))
    print(f"sweep {name}: {d}/{total} done, {r} running, {waiting} to run, {failed} failed attempts; "
          f"{format_eta(eta_seconds(study, grid(cfg), max(1, r)))} at {max(1, r)} worker(s)")
    rows = [str(x.name) for x in cfg.ablation.rows]
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        print(f"  running  {describe(t, rows)}")
    return 0


def main(overrides: list[str], progress: bool = True, show_status: bool = False) -> int:
    if show_status:
        return status(overrides)
    from osdbench.data.datasets import load_dataset
    from osdbench.training.runner import code_version, git_commit

    os.environ["OSDBENCH_CODE_VERSION"] = code_version()  # every worker and job of this sweep: one study
    os.environ["OSDBENCH_GIT_COMMIT"] = git_commit()      # and one commit in their rows, whatever is edited meanwhile
    cfg = compose(overrides)
    from osdbench.plumbing.outputs import require_writable
    from osdbench.training.runner import resolve_device

    resolve_device(cfg)  # before any trial: device=cuda without a GPU
    for folder in (cfg.reports_dir, cfg.runs_dir):  # before hours of training, not after
        require_writable(folder)
    study = load_study(cfg, overrides)
    n_new = ensure_grid(study, cfg)
    done, running, left = progress_counts(study, cfg)
    print(f"sweep {study.study_name}: {len(grid(cfg))} trials ({len(cfg.ablation.rows)} rows x "
          f"{len(all_seeds(cfg))} seeds), {done} done, {n_new} newly queued; storage {storage_url(cfg)}")
    if done == len(grid(cfg)):  # nothing to run: no dataset, no workers
        return _finish(cfg, study)
    if cfg.get("launcher") is not None:
        return _launch(cfg, overrides, study, progress)
    n_workers = resolve_workers(cfg, left + running)
    print(f"{n_workers} worker process(es), 1 torch thread each ({usable_cores()} usable cores)", flush=True)
    bar = ProgressBar(study, cfg, n_workers, progress)
    load_dataset(cfg)  # build the dataset cache once, before any worker starts
    if n_workers == 1:  # in this process (a kill stops everything; the next run resumes); the bar on a thread
        stop = threading.Event()

        def refresh():
            while not stop.wait(2.0):
                bar.update()

        th = threading.Thread(target=refresh, daemon=True)
        th.start()
        single_thread()
        try:
            worker(overrides)
        finally:
            stop.set()
            th.join(timeout=5)
        bar.close()
        return _finish(cfg, study)
    ctx = mp.get_context("spawn")
    failures = ctx.SimpleQueue()  # each failed worker's one line
    procs = [ctx.Process(target=_worker_entry, args=(list(overrides), failures), daemon=False)
             for _ in range(n_workers)]
    # the workers start with SIGINT ignored (a spawned Python keeps an inherited SIG_IGN): a Ctrl-C to the
    # process group while one is still importing torch would otherwise print its traceback; the parent's own
    # handler is back before the first worker runs a trial
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        for p in procs:
            p.start()
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        while any(p.is_alive() for p in procs):
            time.sleep(1.0)
            bar.update()
    finally:
        for p in procs:
            p.join(timeout=0.1)
    bar.close()
    failed = []
    while not failures.empty():
        failed.append(failures.get())
    return _finish(cfg, study, failed[0] if failed else None)


def _launch(cfg, overrides, study, progress: bool) -> int:
    """Submit the workers through submitit (``osdbench/jobs/launch.py``); wait for local jobs, return at once for
    SLURM (follow with ``--status``; the last job writes the table)."""
    from osdbench.data.datasets import load_dataset
    from osdbench.jobs import launch

    warning = launch.shared_storage_warning(cfg, storage_url(cfg))
    if warning:
        print(warning, flush=True)
    load_dataset(cfg)  # the cache is built once here, not by every job
    jobs = launch.submit(cfg, overrides, worker_job)
    ids = ", ".join(str(j.job_id) for j in jobs)
    print(f"submitted {len(jobs)} {cfg.launcher.name} job(s): {ids} (logs in {cfg.launcher.folder}/<job id>/)",
          flush=True)
    if str(cfg.launcher.name) == "slurm":
        print("follow it with the same command and --status; the job that completes the grid writes the table")
        return 0
    bar = ProgressBar(study, cfg, len(jobs), progress)
    while not all(j.done() for j in jobs):
        time.sleep(1.0)
        bar.update()
    bar.close()
    for j in jobs:
        if j.state not in ("DONE", "FINISHED", "COMPLETED"):
            try:
                j.result()
            except Exception as e:  # noqa: BLE001 - report the job's own error line
                print(f"job {j.job_id} failed: {str(e).strip().splitlines()[-1] if str(e).strip() else e}",
                      flush=True)
    return _finish(cfg, study)


class SweepIncomplete(RuntimeError):
    """A worker failed and the grid is not complete; the message is the worker's line and the count."""


def _finish(cfg, study, failure: str | None = None) -> int:
    from osdbench.jobs.report import write_ablation_csv

    d, r, left = progress_counts(study, cfg)
    if d < len(grid(cfg)) and failure:
        raise SweepIncomplete(f"{failure} [sweep incomplete: {d}/{len(grid(cfg))} trials done]")
    if d < len(grid(cfg)):
        print(f"sweep incomplete: {d}/{len(grid(cfg))} trials done; run the same command again to resume",
              flush=True)
        return 1
    path = write_ablation_csv(cfg, study)
    print(f"wrote {path}")
    return 0
