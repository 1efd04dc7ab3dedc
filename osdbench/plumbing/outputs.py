"""Safe writing of result files: atomic (a temporary file in the same folder, then a rename), never an
empty table over an existing one, and filesystem faults reported as one line naming the path.

Every writer of ``reports/`` and ``runs/`` goes through these, so a killed, failing or lesser run never
leaves a half-written or emptied result behind.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Callable
from pathlib import Path

from .config import default_choice


class OutputError(OSError):
    """A result file could not be written; the message names the path and the fix."""


def _explain(path: Path, e: OSError) -> str:
    if e.errno == errno.ENOSPC:
        return f"{path}: no space left on the device; free some space (nothing was replaced) and run again"
    if e.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return (f"{path}: not writable ({e.strerror}); make {path.parent} writable or choose another folder "
                "(reports_dir=..., runs_dir=...)")
    if e.errno == errno.EISDIR:
        return f"{path}: a folder stands there; move it or choose another output path"
    if e.errno in (errno.ENOTDIR, errno.EEXIST):
        return (f"{path}: cannot write there ({e.strerror}: a file stands where a folder is needed); move it or "
                "choose another path")
    return f"{path}: cannot write ({e.strerror or e})"


def output_stem(output: str | Path, suffixes: tuple[str, ...], default_name: str) -> Path:
    """The path stem a command writes ``<stem><suffix>`` files to, from the user's ``-o``: a folder (an existing
    one, or a path ending in ``/``) gets ``default_name`` inside it; one of the command's own ``suffixes`` is
    dropped (``out/walk.npz`` -> ``out/walk``); any other dot stays part of the name (``out/walk.v2`` ->
    ``out/walk.v2.npz``, not ``out/walk.npz``)."""
    text = str(output)
    if not text.strip():
        raise OutputError("-o: empty output path; give a path stem such as out/walk")
    base = Path(output)
    if text.endswith(("/", os.sep)) or base.is_dir():
        return base / default_name
    if base.name in ("", ".", ".."):
        raise OutputError(f"-o {text}: not a file name; give a path stem such as out/walk")
    return base.with_name(base.name[: -len(base.suffix)]) if base.suffix in suffixes else base


def with_extension(stem: Path, suffix: str) -> Path:
    """``stem`` plus ``suffix`` (``walk.v2`` + ``.npz`` -> ``walk.v2.npz``; ``Path.with_suffix`` would replace
    ``.v2``)."""
    return stem.with_name(stem.name + suffix)


def require_writable(folder: str | Path) -> Path:
    """Create ``folder`` if needed and check a file can be written there, before long work starts;
    :class:`OutputError` (one line, the folder and the fix) when it cannot."""
    folder = Path(folder)
    probe = folder / f".osdbench-write-check.{os.getpid()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise OutputError(_explain(probe, e).replace(str(probe), str(folder), 1)) from None
    return folder


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp_path)`` and move the result over ``path``; on any error nothing is left behind."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")  # the suffix kept: writers read it
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise OutputError(_explain(path, e)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def write_table(df, path: str | Path, **to_csv) -> Path:
    """Write a pandas table as CSV; refuses to replace an existing table with an empty one."""
    path = Path(path)
    if len(df) == 0 or len(df.columns) == 0:
        if path.exists():
            raise OutputError(f"{path}: refusing to replace it with an empty table (the run produced no rows); "
                              "the existing file is kept")
        raise OutputError(f"{path}: the run produced no rows; nothing written")
    return atomic_write(path, lambda tmp: df.to_csv(tmp, **to_csv))


def save_npz(path: str | Path, **arrays) -> Path:
    """``np.savez`` through :func:`atomic_write` (a symlink at ``path`` is replaced, never written through)."""
    import numpy as np

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to the temporary name
            np.savez(f, **arrays)

    return atomic_write(path, write)


def save_figure(fig, path: str | Path, **savefig) -> Path:
    suffix = Path(path).suffix  # matplotlib picks the format from the name: keep it on the temporary file
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format=suffix.lstrip(".") or None, **savefig))


def markdown_table(df) -> str:
    """A DataFrame as a GitHub Markdown table (floats to 4 significant digits, NaN as blank)."""
    import math

    def fmt(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.4g}"
        return str(v)

    head = "| " + " | ".join(map(str, df.columns)) + " |\n|" + "---|" * len(df.columns)
    body = ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([head, *body])

def csv_suffix(cfg) -> str:
    """``reports/<ablation>.csv`` for the default profile on its default dataset (``cmu``); other datasets,
    profiles and evaluation datasets get a suffix (``_synthetic``, ``_paper``, ``_eval-cmu``). A profile's own
    dataset is not named (the smoke profile's synthetic data: ``_smoke``)."""
    profile = str(cfg.get("profile_name", "default"))
    parts = []
    if str(cfg.dataset.name) != default_choice("dataset", profile):
        parts.append(str(cfg.dataset.name))
    if profile != "default":
        parts.append(profile)
    if cfg.get("eval_dataset"):  # trained on cfg.dataset, tested on another: never the in-domain table
        parts.append(f"eval-{cfg.eval_dataset}")
    return "".join(f"_{p}" for p in parts)


def run_group(cfg) -> str:
    """The folder under ``runs_dir`` that holds a table's rows: ``<ablation>-<profile>``, and ``-<dataset>`` when
    the table is swept on a dataset other than the profile's default, so that a table swept on two datasets
    keeps two sets of runs (before: the second sweep's runs replaced the first's checkpoints and metrics)."""
    profile = str(cfg.get("profile_name", "default"))
    dataset = str(cfg.dataset.name)
    tag = "" if dataset == default_choice("dataset", profile) else f"-{dataset}"
    return f"{cfg.ablation.name}-{profile}{tag}"
