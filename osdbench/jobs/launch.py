"""Where a sweep's workers run when ``launcher=`` is set: submitit jobs sharing the sweep's storage.

* ``launcher=local`` -- submitit's local executor: ``launcher.workers`` subprocesses on this machine;
* ``launcher=slurm`` -- a submitit job array on a SLURM cluster (``launcher.partition``, ``workers`` = the
  array size, ``timeout_min``, ``cpus_per_task``, ``mem_gb``, ``array_parallelism``).

Both go through ``submitit.AutoExecutor`` with the same parameters, so what the tests run locally is the
code path a cluster runs. Every job is :func:`osdbench.jobs.sweep.worker_job`: it pops WAITING trials from the
study until the grid is complete (a killed or timed-out job leaves its trial to the heartbeat retry), and
the job that sees the grid complete writes the table. Hydra's submitit launcher targets ``@hydra.main``
multirun, not these Optuna workers, so submitit is used directly.
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger("osdbench.jobs.launch")
LAUNCHERS = ("local", "slurm")


def _submitit():
    try:
        import submitit
    except ModuleNotFoundError:
        from osdbench.plumbing.config import ConfigError

        raise ConfigError('launcher= needs submitit: pip install -e ".[cluster]" (or pip install submitit)') from None
    return submitit


def shared_storage_warning(cfg, url: str) -> str | None:
    """A line for SLURM sweeps whose storage is a SQLite file (it must be on a filesystem every node sees,
    and SQLite's locking over NFS is unreliable)."""
    if str(cfg.launcher.name) == "slurm" and url.startswith("sqlite"):
        return (f"warning: storage {url} is a SQLite file: every SLURM job must see it on a shared filesystem, "
                "and SQLite locking over NFS is unreliable; prefer storage=postgresql://user:password@host/db")
    return None


def make_executor(cfg):
    """The ``submitit.AutoExecutor`` for ``cfg.launcher`` (logs and pickles under ``launcher.folder``)."""
    submitit = _submitit()
    lc = cfg.launcher
    name = str(lc.name)
    if name not in LAUNCHERS:
        from osdbench.plumbing.config import ConfigError

        raise ConfigError(f"launcher.name must be one of {', '.join(LAUNCHERS)}, got {name!r}")
    if name == "slurm":
        import shutil

        missing = [tool for tool in ("srun", "sbatch") if shutil.which(tool) is None]
        if missing:
            from osdbench.plumbing.config import ConfigError

            raise ConfigError(f"launcher=slurm needs SLURM's {' and '.join(missing)} on PATH: run the sweep on a "
                              "SLURM login node, or use launcher=local")
    folder = Path(str(lc.folder)) / "%j"
    ex = submitit.AutoExecutor(folder=str(folder), cluster=name)
    params = {"timeout_min": int(lc.timeout_min), "cpus_per_task": int(lc.cpus_per_task),
              "name": f"osdbench-{cfg.ablation.name}"}
    if name == "slurm":
        if lc.get("partition"):
            params["slurm_partition"] = str(lc.partition)
        params["mem_gb"] = float(lc.mem_gb)
        params["slurm_array_parallelism"] = int(lc.get("array_parallelism") or lc.workers)
        for k, v in (lc.get("additional_parameters") or {}).items():
            params.setdefault("slurm_additional_parameters", {})[str(k)] = v
    ex.update_parameters(**params)
    return ex


def submit(cfg, overrides: list[str], job) -> list:
    """Submit ``launcher.workers`` calls ``job(overrides)`` as one array (the sweep passes its worker,
    :func:`osdbench.jobs.sweep.worker_job`); returns the submitit jobs."""
    ex = make_executor(cfg)
    n = int(cfg.launcher.workers)
    jobs = ex.map_array(job, [list(overrides)] * n)
    return jobs
