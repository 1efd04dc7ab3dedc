"""One-line messages for errors that no command turned into its own: what the command line prints (``osdbench:
error: ...``) and what a sweep's worker process reports to the sweep that started it."""

from __future__ import annotations

import errno
import sqlite3

#: what to do about an operating-system error, by its type
OS_FIXES = {
    FileNotFoundError: "check the path",
    IsADirectoryError: "a folder stands where a file is read or written; move it or name the file",
    NotADirectoryError: "a file stands where a folder is needed; move it or choose another folder",
    PermissionError: "check the permissions, or choose a folder you can write (runs_dir=..., reports_dir=..., -o)",
    FileExistsError: "move it or choose another path",
}


def one_line(e: BaseException) -> str:
    """One line for an error no command turned into its own message: a storage that cannot be written, an
    operating-system error as the path, what happened and the fix; a lack of memory with the sizes to lower;
    anything else with its type and the way to see its traceback."""
    storage = storage_fault(e)
    if storage:
        return storage
    if isinstance(e, OSError) and (e.filename or e.strerror):
        where = f"{e.filename}: " if e.filename else ""
        if e.errno == errno.ENOSPC:
            return f"{where}no space left on the device; free some space and run the same command again"
        fix = next((f for t, f in OS_FIXES.items() if isinstance(e, t)), "check the path and the device")
        return f"{where}{e.strerror or e}; {fix}"
    if isinstance(e, MemoryError):
        return ("out of memory; lower the sizes (trainer.batch_size, dataset.window, a shorter input) and run "
                "again")
    text = str(e).splitlines()[0] if str(e) else ""
    return f"{type(e).__name__}: {text} (unexpected; rerun with -v for the traceback and report it)"


def _chain(e: BaseException):
    """``e`` and the exceptions it was raised from or during, newest first."""
    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        yield e
        e = e.__cause__ or e.__context__


def storage_fault(e: BaseException) -> str | None:
    """The line for a study storage that could not be written (a full disk, a read-only or locked database),
    found anywhere in ``e``'s chain (Optuna wraps the database's error, and its own assertion may follow);
    None when the chain holds none."""
    texts = [str(err).splitlines()[0] if str(err) else "" for err in _chain(e)
             if isinstance(err, sqlite3.OperationalError)
             or type(err).__name__ in ("OperationalError", "StorageInternalError")]
    if not texts:
        return None
    every = " ".join(texts)
    if "full" in every:
        return ("the sweep's storage could not be written (database or disk is full); free some space and run the "
                "same command again to resume (completed trials are kept)")
    if "readonly" in every or "read-only" in every:
        return ("the sweep's storage is read-only; make it writable (or storage=... elsewhere) and run the same "
                "command again to resume")
    if "locked" in every:
        return ("the sweep's storage is locked by another process; wait for it, or use PostgreSQL for many "
                "workers (docs/scaling.md), and run the same command again")
    return f"the sweep's storage failed ({texts[-1][:160]}); run the same command again to resume"
