"""Evaluation of a system on a window dataset: per-window metrics and their summary."""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from osdbench.core.metrics import ALL_METRICS, compute_metrics


@torch.no_grad()
def evaluate(system, dataset, batch_size: int = 64, metrics=ALL_METRICS, keep_outputs: int = 0,
             from_frame: int = 1):
    """Roll the system over every window of ``dataset`` (WindowDataset).

    Metrics are computed over frames ``from_frame`` ... T-1 (1: the authors' protocol, frame 0 is the
    given start and scores nothing). Returns (per-window DataFrame with one column per metric and a
    ``window`` name column,
    dict of kept outputs for the first ``keep_outputs`` windows: q, q_obs, q_gt (B, T, 67), k_diag,
    p, p_gt (B, T, 26, 3) predicted and ground-truth keypoints, contacts (B, T, 2)).
    """
    system.eval()
    rows = []
    kept: dict[str, list] = {}
    n = len(dataset)
    tens = dataset.tensors
    for lo in range(0, n, batch_size):
        sl = slice(lo, min(n, lo + batch_size))
        obs = tens["observation"][sl]
        subject = tens["bone_log_scale"][sl] if "bone_log_scale" in tens else None
        out = system.rollout(obs, tens["valid"][sl] if "valid" in tens else None, subject)
        # a controller's keypoints come from its rotations (dynamics=quamo); the others' from the poses
        pred = out["keypoints"].float() if "keypoints" in out else system.keypoints(out["q"].float(), subject)
        f = slice(int(from_frame), None)
        m = compute_metrics(pred[:, f], tens["keypoints"][sl][:, f], tens["contacts"][sl][:, f], metrics)
        rows.append(pd.DataFrame({k: v.cpu().numpy() for k, v in m.items()}))
        if keep_outputs and lo < keep_outputs:
            take = slice(0, min(keep_outputs - lo, obs.shape[0]))
            for key, val in (("q", out["q"]), ("q_obs", obs), ("q_gt", tens["q"][sl]),
                             ("k_diag", out.get("k_diag")), ("p", pred), ("p_gt", tens["keypoints"][sl]),
                             ("contacts", tens["contacts"][sl])):
                if val is not None:
                    kept.setdefault(key, []).append(val[take].cpu().numpy())
    df = pd.concat(rows, ignore_index=True)
    df.insert(0, "window", dataset.names[: len(df)])
    df.insert(1, "kind", list(getattr(dataset, "kinds", ["?"] * len(df)))[: len(df)])
    return df, {k: np.concatenate(v) for k, v in kept.items()}


#: the columns of an evaluation frame that name a window rather than measure it
LABEL_COLUMNS = ("window", "kind")


def summarize(df: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Mean and std over windows for each metric column."""
    return {c: {"mean": float(df[c].mean()), "std": float(df[c].std(ddof=0))}
            for c in df.columns if c not in LABEL_COLUMNS}


def summarize_by_kind(df: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per kind of motion (the ``kind`` column of :func:`evaluate`'s frame): its number of windows and the mean
    over them of each metric, ``{kind: {"windows": n, metric: mean, ...}}``."""
    if "kind" not in df.columns:
        return {}
    metrics = [c for c in df.columns if c not in LABEL_COLUMNS]
    return {str(kind): {"windows": int(len(part)), **{m: float(part[m].mean()) for m in metrics}}
            for kind, part in df.groupby("kind", sort=True)}
