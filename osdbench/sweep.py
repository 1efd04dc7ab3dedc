"""``osdbench sweep ablation=X``: every (row, seed) of a paper table as a trial of one Optuna study.

* The study lives in an RDB storage: ``sqlite:///<runs_dir>/sweeps.db`` by default, ``storage=postgresql://…``
  to share one sweep across machines. Its name encodes ablation, dataset, profile and the extra overrides.
* The grid (rows x seeds) is enqueued once; workers pop WAITING trials atomically, so N workers (processes
  via ``n_workers=N``, or machines running the same command) split the work.
* The study name includes the code version (commit, plus a hash of uncommitted changes): results of
  older code are never reported as this code's. Completed trials are never rerun. A killed worker leaves its trial RUNNING; its heartbeat stops, Optuna
  marks it FAILED after the grace period and ``RetryHeartbeatStaleTrialCallback`` re-enqueues it, so running the
  same command again finishes the remaining trials (``kill -9`` included).
* When the grid is complete, ``reports/<ablation>.csv`` is written from the stored trials (pandas).
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing as mp
import time
import warnings
from pathlib import Path

import optuna
from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.trial import TrialState

from osdbench.config import compose

log = logging.getLogger("osdbench.sweep")
HEARTBEAT_S = 2
GRACE_S = 6


def storage_url(cfg) -> str:
    if cfg.get("storage"):
        return str(cfg.storage)
    Path(cfg.runs_dir).mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{Path(cfg.runs_dir).resolve() / 'sweeps.db'}"


def _storage_error(url: str, e: Exception) -> Exception:
    """One line for a storage fault: the URL or file, what is wrong, the fix."""
    from osdbench.config import ConfigError
    from osdbench.outputs import OutputError

    msg = str(e).splitlines()[0] if str(e) else type(e).__name__
    scheme = url.split(":", 1)[0]
    where = url[len("sqlite:///"):] if url.startswith("sqlite:///") else url
    if isinstance(e, ModuleNotFoundError) or "No module named" in msg or "Failed to import DB access" in msg:
        return ConfigError(f"storage={url}: the database driver is not installed ({msg}); for PostgreSQL run "
                           "pip install psycopg2-binary")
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


def make_storage(url: str) -> RDBStorage:
    """The Optuna RDB storage; creating its tables races safely with other processes doing the same."""
    from sqlalchemy.exc import SQLAlchemyError

    kw = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    for attempt in range(5):
        try:
            return RDBStorage(url, engine_kwargs=kw, heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S,
                              heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=3))
        except (SQLAlchemyError, ImportError, ValueError) as e:
            racing = ("already exists", "UNIQUE constraint failed", "duplicate key")
            if any(r in str(e) for r in racing) and attempt < 4:  # another process created the schema meanwhile
                time.sleep(0.2 * (attempt + 1))
                continue
            raise _storage_error(url, e) from None
    raise AssertionError("unreachable")


#: overrides that change where or how fast results are made, never the results: not part of a study's identity
NOT_IDENTITY = ("ablation=", "n_workers=", "storage=", "device=", "reports_dir=", "runs_dir=", "cache_dir=",
                "compile=", "plots=")


def _extra_overrides(overrides: list[str]) -> list[str]:
    return sorted(o for o in overrides if not o.lstrip("+~").startswith(NOT_IDENTITY))


def study_name(cfg, overrides: list[str]) -> str:
    """``<ablation>-<dataset>-<profile>-<tag>``; the tag hashes the extra overrides and the code version
    (:func:`osdbench.runner.code_version`): after a code change the same command starts a new study
    instead of reporting trials that older code made."""
    from osdbench.runner import code_version

    extra = _extra_overrides(overrides)
    tag = hashlib.sha256(json.dumps([extra, code_version()]).encode()).hexdigest()[:8]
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
    for t in study.get_trials(deepcopy=False, states=states):
        if "row" in t.params or "row" in t.system_attrs.get("fixed_params", {}):
            params = t.params or t.system_attrs["fixed_params"]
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
    name = f"{cfg.ablation.name}-{cfg.get('profile_name', 'default')}/{slug(r.name)}"
    base = [o for o in overrides if not o.startswith(("n_workers=", "storage="))]
    return compose(base + list(r.overrides) + [f"seed={seed}", f"name={name}"])


def slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text).strip("_")


def objective_factory(cfg, overrides):
    from osdbench.runner import run

    def objective(trial: optuna.Trial) -> float:
        row = trial.suggest_categorical("row", list(range(len(cfg.ablation.rows))))
        seed = trial.suggest_categorical("seed", all_seeds(cfg))
        done = _trial_keys(trial.study, (TrialState.COMPLETE,)).get((row, seed))
        if done:  # another worker finished this grid point while we were starting: never run it twice
            raise optuna.TrialPruned(f"grid point {(row, seed)} already complete (trial {done[0].number})")
        rcfg = row_config(cfg, overrides, row, seed)
        result = run(rcfg, progress=False, print_table=False)
        trial.set_user_attr("result", json.dumps(result))
        trial.set_user_attr("row_name", str(cfg.ablation.rows[row].name))
        return float(result["metrics"]["mpjpe"]["mean"])

    return objective


def load_study(cfg, overrides, create: bool = True):
    storage = make_storage(storage_url(cfg))
    name = study_name(cfg, overrides)
    rows = list(range(len(cfg.ablation.rows)))
    sampler = optuna.samplers.GridSampler({"row": rows, "seed": all_seeds(cfg)}, seed=0)
    return optuna.create_study(study_name=name, storage=storage, sampler=sampler, direction="minimize",
                               load_if_exists=create)


def worker(overrides: list[str], quiet: bool = True, on_progress=None) -> None:
    """Pop and run WAITING trials until the grid is complete (waits for other workers' trials)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING if quiet else optuna.logging.INFO)
    logging.getLogger("osdbench").setLevel(logging.WARNING)
    from osdbench.runner import git_commit

    git_commit()  # pin the commit this worker runs before any row starts
    cfg = compose(overrides)
    study = load_study(cfg, overrides)
    objective = objective_factory(cfg, overrides)
    total = len(grid(cfg))
    while True:
        with warnings.catch_warnings():  # experimental API since Optuna 2.9, stable in practice
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)  # killed workers' trials -> FAILED -> re-enqueued
        waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
        complete = _trial_keys(study, (TrialState.COMPLETE,))
        if len(complete) >= total:
            return
        if on_progress:
            on_progress()
        if waiting:
            study.optimize(objective, n_trials=1, catch=())
            continue
        if not study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            return  # nothing queued or running but incomplete: retries exhausted; main() reports it
        time.sleep(HEARTBEAT_S)  # other workers' trials are running (or a killed one awaits its grace)


def _worker_entry(overrides):
    worker(overrides)


def progress_counts(study, cfg) -> tuple[int, int, int]:
    total = len(grid(cfg))
    done = len(_trial_keys(study, (TrialState.COMPLETE,)))
    running = len(_trial_keys(study, (TrialState.RUNNING,)))
    return done, running, total - done - running


def main(overrides: list[str], progress: bool = True) -> int:
    from tqdm import tqdm

    cfg = compose(overrides)
    study = load_study(cfg, overrides)
    n_new = ensure_grid(study, cfg)
    done, running, left = progress_counts(study, cfg)
    print(f"sweep {study.study_name}: {len(grid(cfg))} trials ({len(cfg.ablation.rows)} rows x "
          f"{len(all_seeds(cfg))} seeds), {done} done, {n_new} newly queued; storage {storage_url(cfg)}")
    n_workers = max(1, int(cfg.n_workers))
    if n_workers == 1:  # in this process: a kill stops everything, the next run resumes
        bar = tqdm(total=len(grid(cfg)), initial=done, desc=cfg.ablation.name, disable=not progress, unit="trial")

        def update():
            d, r, left = progress_counts(study, cfg)
            bar.n = d
            bar.set_postfix_str(f"running {r}, left {left}")
            bar.refresh()

        worker(overrides, on_progress=update)
        update()
        bar.close()
        return _finish(cfg, study)
    from osdbench.data.datasets import load_dataset

    load_dataset(cfg)  # build the dataset cache once, before the workers start
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_worker_entry, args=(list(overrides),), daemon=False) for _ in range(n_workers)]
    for p in procs:
        p.start()
    bar = tqdm(total=len(grid(cfg)), initial=done, desc=cfg.ablation.name, disable=not progress, unit="trial")
    try:
        while any(p.is_alive() for p in procs):
            time.sleep(1.0)
            d, r, left = progress_counts(study, cfg)
            bar.n = d
            bar.set_postfix_str(f"running {r}, left {left}")
            bar.refresh()
    finally:
        for p in procs:
            p.join(timeout=0.1)
    bar.close()
    return _finish(cfg, study)


def _finish(cfg, study) -> int:
    from osdbench.report import write_ablation_csv

    d, r, left = progress_counts(study, cfg)
    if d < len(grid(cfg)):
        print(f"sweep incomplete: {d}/{len(grid(cfg))} trials done; run the same command again to resume",
              flush=True)
        return 1
    path = write_ablation_csv(cfg, study)
    print(f"wrote {path}")
    return 0
