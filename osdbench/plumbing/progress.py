"""Live progress of a sweep's trials.

A worker reports its running trial's epoch and step into the study (the trial's ``progress`` user
attribute, at most every ``every_s`` seconds, through the RDB storage every worker shares); the sweep's
bar and ``osdbench sweep ... --status`` read it back, so a trial that trains for minutes is visible from
any machine that reaches the storage. The ETA comes from the completed trials' durations.
"""

from __future__ import annotations

import time
from typing import Callable

import lightning as L
from optuna.trial import TrialState


class TrialProgress(L.Callback):
    """Lightning callback: ``report({"epoch", "max_epochs", "step", "steps"})`` during training, throttled
    to one call per ``every_s`` seconds (and at each epoch's end). Observes only: training is unchanged."""

    def __init__(self, report: Callable[[dict], None], every_s: float = 5.0):
        self.report = report
        self.every_s = float(every_s)
        self._last = 0.0

    def _send(self, trainer, step: int) -> None:
        self._last = time.monotonic()
        steps = trainer.num_training_batches
        self.report({"epoch": int(trainer.current_epoch), "max_epochs": int(trainer.max_epochs),
                     "step": int(step), "steps": int(steps) if steps != float("inf") else None})

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if time.monotonic() - self._last >= self.every_s:
            self._send(trainer, batch_idx + 1)

    def on_train_epoch_end(self, trainer, pl_module):
        self._send(trainer, trainer.num_training_batches)


def grid_params(t) -> dict:
    """A sweep trial's {"row", "seed"}: its enqueued fixed parameters (complete from the start), else what
    it has suggested so far -- a running trial suggests "row" a moment before "seed", so callers must not
    assume both ({} when either is missing)."""
    p = t.system_attrs.get("fixed_params") or t.params
    return p if "row" in p and "seed" in p else {}



def describe(t, row_names: list[str]) -> str:
    """One running trial as "OSDCap s1: epoch 2/4, step 13/27" (or "... evaluating" / "... starting")."""
    p = grid_params(t)
    name = row_names[int(p["row"])] if "row" in p and int(p["row"]) < len(row_names) else f"trial {t.number}"
    head = f"{name} s{p.get('seed', '?')}"
    prog = t.user_attrs.get("progress")
    if not prog:
        return f"{head}: starting"
    if prog.get("phase") == "evaluating":
        return f"{head}: evaluating"
    steps = f"/{prog['steps']}" if prog.get("steps") else ""
    return f"{head}: epoch {prog['epoch'] + 1}/{prog['max_epochs']}, step {prog['step']}{steps}"


def eta_seconds(study, grid_points: list[tuple[int, int]], workers: int) -> float | None:
    """Remaining time: each grid point not yet complete costs its row's mean completed duration; a row with
    none yet costs the longest known (a completed row's mean or a running trial's time so far: untrained rows
    finish in a second and must not make a trained row look cheap); spread over ``workers``; a running trial
    counts half."""
    import datetime

    done: dict[int, list[float]] = {}
    complete, running = set(), set()
    elapsed = [0.0]
    now = datetime.datetime.now()
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING)):
        p = grid_params(t)
        if "row" not in p:
            continue
        key = (int(p["row"]), int(p["seed"]))
        if t.state == TrialState.COMPLETE:
            complete.add(key)
            if t.datetime_start and t.datetime_complete:
                done.setdefault(key[0], []).append((t.datetime_complete - t.datetime_start).total_seconds())
        else:
            running.add(key)
            if t.datetime_start:
                elapsed.append((now - t.datetime_start).total_seconds())
    if not done:
        return None
    means = {row: sum(ds) / len(ds) for row, ds in done.items()}
    unknown = max([*means.values(), *elapsed])
    left = 0.0
    for row, seed in grid_points:
        if (row, seed) in complete:
            continue
        cost = means.get(row, unknown)
        left += cost * (0.5 if (row, seed) in running else 1.0)
    return left / max(1, workers)


def format_eta(seconds: float | None) -> str:
    if seconds is None:
        return "ETA ?"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"ETA {h}h{m:02d}m" if h else f"ETA {m}m{s:02d}s"
