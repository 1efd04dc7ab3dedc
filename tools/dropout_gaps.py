"""Where a row loses frames with observations missing: MPJPE by frames since the last observation.

``python tools/dropout_gaps.py 'runs/dropout-default/OSDCap_50/seed*' ... --out reports/dropout_gaps`` rolls
each trained run over its own evaluation windows (its config's data, split and ``observation.dropout_rate``)
and splits the benchmark's MPJPE (root-aligned, frames 1..T-1) by the age of the frame's observation: 0 where
the frame is observed, n where the last observation is n frames old (the gap's n-th missing frame;
``--max-age`` and above pooled), beside the held observation's at the same frames (what the TRACE (held) row
outputs there). A row that carries a gap by its prediction loses less than the held observation as the age
grows; one that falls apart loses more; one that rejoins the observation slowly after a gap loses at age 0.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from learning_curve import _cpu  # noqa: E402
from run_args import add_runs_argument, run_dirs  # noqa: E402


def observation_age(valid: np.ndarray) -> np.ndarray:
    """(B, T) 1 = observed -> (B, T) frames since the last observation (0 where observed; frame 0 is observed)."""
    age = np.zeros(valid.shape, dtype=np.int64)
    for t in range(1, valid.shape[1]):
        age[:, t] = np.where(valid[:, t] > 0.5, 0, age[:, t - 1] + 1)
    return age


def per_frame_mpjpe(system, tens: dict) -> tuple[np.ndarray, np.ndarray]:
    """(row's, held observation's) root-aligned MPJPE per frame (B, T) in mm, on the windows ``tens``."""
    from osdbench.core.metrics import joint_errors

    subject = tens.get("bone_log_scale")
    system.eval()
    with torch.no_grad():
        out = system.rollout(tens["observation"], tens.get("valid"), subject)
        pred = out["keypoints"].float() if "keypoints" in out else system.keypoints(out["q"].float(), subject)
        held = system.keypoints(tens["observation"].float(), subject)
    mm = lambda p: (joint_errors(p, tens["keypoints"]).mean(-1) * 1000).numpy()  # noqa: E731
    return mm(pred), mm(held)


def frames_since_gap(valid: np.ndarray) -> np.ndarray:
    """(B, T) 1 = observed -> (B, T): at an observed frame that follows a gap, its count since the gap ended (1:
    the first observed frame after it); 0 at missing frames and at observed frames no gap has preceded."""
    since = np.zeros(valid.shape, dtype=np.int64)
    for t in range(1, valid.shape[1]):
        observed, was_missing = valid[:, t] > 0.5, valid[:, t - 1] <= 0.5
        counting = np.where(since[:, t - 1] > 0, since[:, t - 1] + 1, 0)
        since[:, t] = np.where(observed, np.where(was_missing, 1, counting), 0)
    return since


def by_recovery(err: np.ndarray, held: np.ndarray, since: np.ndarray, max_since: int) -> dict:
    """Mean of the row's and the held observation's per-frame errors over the observed frames k = 1 ..
    ``max_since`` after a gap (frames 1..T-1): how fast the row rejoins the observation."""
    err, held, since = err[:, 1:], held[:, 1:], since[:, 1:]
    row = {}
    for k in range(1, max_since + 1):
        m = since == k
        row[f"after {k}"] = float(err[m].mean()) if m.any() else float("nan")
        row[f"held after {k}"] = float(held[m].mean()) if m.any() else float("nan")
    return row


def by_age(err: np.ndarray, held: np.ndarray, age: np.ndarray, max_age: int) -> dict:
    """Mean of the row's and the held observation's per-frame errors over frames 1..T-1 at each age."""
    err, held, age = err[:, 1:], held[:, 1:], np.minimum(age[:, 1:], max_age)
    row = {"MPJPE": float(err.mean()), "held": float(held.mean())}
    for a in range(max_age + 1):
        m = age == a
        label = f"{a}+" if a == max_age else str(a)
        row[f"age {label}"] = float(err[m].mean()) if m.any() else float("nan")
        row[f"held {label}"] = float(held[m].mean()) if m.any() else float("nan")
        row[f"frames {label}"] = int(m.sum())
    return row


def main() -> int:
    from omegaconf import OmegaConf

    from osdbench.data.datamodule import MotionDataModule
    from osdbench.method.loop_rules import AFTER_GAP_RULES
    from osdbench.plumbing.outputs import markdown_table
    from osdbench.training.runner import load_system, run_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_runs_argument(ap)
    ap.add_argument("--max-age", type=int, default=8)
    ap.add_argument("--max-since", type=int, default=6, help="observed frames after a gap shown")
    ap.add_argument("--after-gap", default=None, choices=("continue", "restart"),
                    help="score with this model.after_gap rule in place of the run's (its weights as trained)")
    ap.add_argument("--data", nargs="*", default=[], metavar="KEY=VALUE",
                    help="overrides of the runs' observation or dataset for the evaluation only (e.g. "
                    "observation.dropout_rate=0.5: a row trained without gaps, scored with them)")
    ap.add_argument("--out", default="reports/dropout_gaps")
    a = ap.parse_args()
    torch.set_num_threads(2)
    rows = []
    for d in run_dirs(a.runs):
        cfg = run_config(d)
        if a.data:
            cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist(a.data))
        dm = MotionDataModule(cfg)
        dm.setup()
        tens = dm.test_set.tensors
        valid = tens["valid"].numpy() if "valid" in tens else np.ones(tens["observation"].shape[:2])
        system = load_system(d)
        if a.after_gap:
            system.after_gap = AFTER_GAP_RULES[a.after_gap]()
        err, held = per_frame_mpjpe(system, tens)
        rows.append({"run": d, "dropout": float(cfg.observation.dropout_rate),
                     "trained at": float(run_config(d).observation.dropout_rate),
                     "gap rule": system.after_gap.name,
                     **by_age(err, held, observation_age(valid), a.max_age),
                     **by_recovery(err, held, frames_since_gap(valid), a.max_since)})
        print({k: round(v, 1) if isinstance(v, float) else v for k, v in rows[-1].items()}, flush=True)
    df = pd.DataFrame(rows)
    dest = Path(a.out)
    dest.parent.mkdir(parents=True, exist_ok=True)
    df.round(2).to_csv(dest.with_suffix(".csv"), index=False)
    df["row"] = [Path(d).parent.name for d in df["run"]]  # a sweep's row folder; its seeds averaged
    numeric = [c for c in df.columns if c not in ("run", "row", "gap rule")]
    per_row = df.groupby("row", sort=False)[numeric].mean()
    per_row["seeds"] = df.groupby("row", sort=False).size()
    show = pd.DataFrame({"row": per_row.index, "seeds": per_row["seeds"].to_numpy(),
                         "missing": [f"{100 * r:.0f} %" for r in per_row["dropout"]],
                         "trained at": [f"{100 * r:.0f} %" for r in per_row["trained at"]],
                         "after a gap": df.groupby("row", sort=False)["gap rule"].first().to_numpy(),
                         "MPJPE": per_row["MPJPE"].round(1).to_numpy(), "held": per_row["held"].round(1).to_numpy()})
    for c in [c for c in df.columns if c.startswith("age ")]:
        label = c[4:]
        show[f"{label}: row / held"] = ["–" if np.isnan(r[c]) else f"{r[c]:.1f} / {r['held ' + label]:.1f}"
                                        for _, r in per_row.iterrows()]
    after = pd.DataFrame({"row": per_row.index})
    for c in [c for c in df.columns if c.startswith("after ")]:
        after[c[6:]] = ["–" if np.isnan(r[c]) else f"{r[c]:.1f} / {r['held ' + c]:.1f}" for _, r in per_row.iterrows()]
    frames = per_row.loc[per_row["dropout"].idxmax(), [c for c in df.columns if c.startswith("frames ")]].astype(int)
    cmd = "python tools/dropout_gaps.py " + " ".join(sys.argv[1:])
    lines = ["# MPJPE by frames since the last observation (measured)", "",
             f"`{cmd}`; {_cpu()}. mm, root-aligned, frames 1..T-1 of each run's evaluation windows, the mean over "
             "each row's seeds (per run: the .csv); age 0: an observed frame, n: the n-th frame of a gap; `held`: "
             "the held observation at the same frames (the TRACE (held) row there).", "",
             markdown_table(show), "",
             f"Frames per age ({per_row['dropout'].idxmax()}): "
             + ", ".join(f"{k[7:]}: {v}" for k, v in frames.items()) + ".", "",
             "## Rejoining the observation: the observed frames after a gap", "",
             "Row / held MPJPE at the k-th observed frame after a gap (k = 1: the first).", "",
             markdown_table(after), ""]
    dest.with_suffix(".md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
