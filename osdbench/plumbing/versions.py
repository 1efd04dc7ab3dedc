"""What code this process runs: the package version and the checkout's commit (lowest layer: the loaders of
shipped models and the run records both name it)."""

from __future__ import annotations

import functools
import os
import subprocess
from pathlib import Path


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """HEAD of the checkout this process started from (+ "-dirty" with uncommitted changes to tracked files
    outside ``reports/``, which the jobs themselves rewrite).

    Cached at first use, so a long sweep records the code it is running, not a later HEAD; a sweep pins it for
    its workers and jobs in ``OSDBENCH_GIT_COMMIT`` when it starts (before its dataset is built: an edit made
    while the sweep runs must not label its rows ``-dirty``).
    """
    pinned = os.environ.get("OSDBENCH_GIT_COMMIT")
    if pinned:
        return pinned
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True, cwd=here).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                                text=True, check=True, cwd=here).stdout.splitlines()
        dirty = [line for line in status if not line[3:].startswith("reports/")]  # our own outputs don't count
        return head + ("-dirty" if dirty else "")
    except Exception:  # noqa: BLE001 - not a git checkout (installed wheel)
        return "unknown"


#: the installed distributions a run's numbers depend on (their versions go into each run's metrics.json)
RESULT_LIBRARIES = ("osdbench", "torch", "numpy", "scipy", "pin", "lightning", "filterpy", "optuna", "pandas")


@functools.lru_cache(maxsize=1)
def library_versions() -> dict[str, str]:
    """Python's and each of :data:`RESULT_LIBRARIES`' installed version ("not installed" where absent), as
    ``importlib.metadata`` reads them (no import of the libraries themselves)."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    found = {"python": platform.python_version()}
    for name in RESULT_LIBRARIES:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    return found
