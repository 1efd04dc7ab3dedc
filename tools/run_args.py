"""The run-folder arguments the measuring tools share: ``RUN_DIR ...``, where a quoted glob stands for its
matches (so a report's command line names a row's seeds as ``'runs/<table>-default/<row>/seed*'``)."""

from __future__ import annotations

import argparse
import glob


def add_runs_argument(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders; a quoted glob ('.../seed*') is expanded")


def run_dirs(patterns: list[str]) -> list[str]:
    """The run folders ``patterns`` name, in order: a pattern with a glob character stands for its sorted
    matches, any other for itself."""
    return [m for p in patterns for m in (sorted(glob.glob(p)) if any(ch in p for ch in "*?[") else [p])]
