"""Results per kind of motion: each row of a table scored on each kind of the test split (walk, dance, ...).

A table's figures average over every test window, so a row that gains on the kinds the test split is full of
and loses on the others reads as a plain gain. ``osdbench sweep`` writes ``<table>_by_kind.csv`` beside the
table (one record per row and kind: the kind's windows, the seeds, ``<metric>_mean`` / ``_std`` over seeds,
from each run's ``metrics_by_kind``: :func:`osdbench.training.evaluate.summarize_by_kind`) and ``osdbench
report`` renders it as ``<table>_by_kind.md``: rows x kinds, MPJPE / MPJPE-G in each cell.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

log = logging.getLogger(__name__)

#: the metrics of the per-kind table (root-relative and global position error, mm)
BY_KIND_METRICS = ("mpjpe", "mpjpe_g")
COLUMNS = ("row", "kind", "windows", "seeds", "git_commit")


def by_kind_path(table_csv: Path) -> Path:
    """``reports/<table>.csv`` -> ``reports/<table>_by_kind.csv``."""
    return table_csv.with_name(f"{table_csv.stem}_by_kind.csv")


def by_kind_frame(cfg, results: dict[int, list[dict]]) -> pd.DataFrame:
    """One record per (row, kind) of ``cfg.ablation``'s rows: the kind's test windows, the seeds that scored it,
    and each of :data:`BY_KIND_METRICS`' mean and std over those seeds. ``results``: row index -> the runs'
    result dicts (``osdbench.training.runner.run``); runs without ``metrics_by_kind`` (recorded before it
    existed) are left out. Empty when no run has it."""
    records = []
    for i, row in enumerate(cfg.ablation.rows):
        runs = [r for r in results.get(i, []) if r.get("metrics_by_kind")]
        for kind in sorted({k for r in runs for k in r["metrics_by_kind"]}):
            per_seed = [r["metrics_by_kind"][kind] for r in runs if kind in r["metrics_by_kind"]]
            rec = {"row": str(row.name), "kind": kind, "windows": int(per_seed[0]["windows"]),
                   "seeds": len(per_seed), "git_commit": str(runs[0].get("git_commit", "?"))}
            for m in BY_KIND_METRICS:
                vals = np.array([p[m] for p in per_seed if m in p], dtype=float)
                rec[f"{m}_mean"] = float(vals.mean()) if vals.size else np.nan
                rec[f"{m}_std"] = float(vals.std(ddof=0)) if vals.size else np.nan
            records.append(rec)
    return pd.DataFrame.from_records(records)


def read_by_kind(path: Path) -> pd.DataFrame:
    """A ``_by_kind.csv``, checked for the columns :func:`to_markdown` reads (one line naming the file)."""
    try:
        df = pd.read_csv(path, dtype={"git_commit": str})
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a readable per-kind table ({str(e).splitlines()[0]}); rerun `osdbench "
                         "sweep` for this ablation") from None
    missing = [c for c in (*COLUMNS, *(f"{m}_mean" for m in BY_KIND_METRICS)) if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: column '{missing[0]}' missing; rerun `osdbench sweep` for this ablation")
    return df


def _cell(rec: pd.Series) -> str:
    vals = [rec.get(f"{m}_mean", np.nan) for m in BY_KIND_METRICS]
    return " / ".join("n/a" if pd.isna(v) else f"{v:.1f}" for v in vals)


def to_markdown(df: pd.DataFrame, title: str, rows: list[str]) -> str:
    """Rows (in the table's order) x kinds (most windows first), each cell ``MPJPE / MPJPE-G`` (mm, mean over
    seeds); the lowest MPJPE of each kind in bold."""
    kinds = (df.groupby("kind")["windows"].max().sort_values(ascending=False, kind="stable").index.tolist())
    windows = df.groupby("kind")["windows"].max()
    head = ["row", *[f"{k} ({int(windows[k])} windows)" for k in kinds]]
    scored = {k: df[df["kind"] == k]["mpjpe_mean"] for k in kinds}
    best = {k: col.idxmin() for k, col in scored.items() if col.notna().any()}
    lines = [f"## {title}: per kind of motion", "",
             f"{' / '.join(m.upper().replace('_G', '-G') for m in BY_KIND_METRICS)} in mm per kind of the test split "
             f"(mean over {int(df['seeds'].max())} seed(s); the lowest MPJPE of a kind in bold).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in [r for r in rows if r in set(df["row"])]:
        cells = [name]
        for k in kinds:
            hit = df[(df["row"] == name) & (df["kind"] == k)]
            if hit.empty:
                cells.append("-")
                continue
            text = _cell(hit.iloc[0])
            cells.append(f"**{text}**" if best.get(k) == hit.index[0] else text)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render(table_csv: Path, title: str, rows: list[str], table_commit: str | None = None) -> Path | None:
    """``<table>_by_kind.md`` from ``<table>_by_kind.csv`` when the sweep wrote one; None otherwise."""
    from osdbench.plumbing import outputs

    path = by_kind_path(table_csv)
    if not path.exists():
        return None
    df = read_by_kind(path)
    if df.empty:
        return None
    commit = str(df["git_commit"].iloc[0])
    if table_commit is not None and commit != str(table_commit):
        log.warning("%s: written at %s, the table at %s (rerun the sweep to match them)", path, commit, table_commit)
    return outputs.write_text(path.with_suffix(".md"), to_markdown(df, title, rows))
