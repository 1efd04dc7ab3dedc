"""Does a trained row's contact head know when a foot is down, and where do its feet stand when one is?

``python tools/contact_diagnosis.py 'runs/physics-default/OSDCap/seed*' ... --out reports/contact_diagnosis``
rolls each trained run over its own evaluation windows (its config's data and split) and compares the contact
head's probabilities rho (B, T, 2) with the ground truth's contacts, frames 1..T-1, per foot:

* ``contact rate``: the share of foot-frames the ground truth has in contact;
* ``rho in / out``: the head's mean probability on the ground truth's contact and non-contact foot-frames, and
  ``AUC`` (the probability that a contact frame gets a higher rho than a non-contact one; 0.5: no information);
* ``recall`` / ``precision`` of ``rho > 0.5`` against the ground truth's contacts;
* ``float``: the output's foot points over the ground truth's (the mean of a foot's 3 points, mm), pooled over
  all contact foot-frames and over those the head calls down (the benchmark's ``foot_float`` averages each
  window first, so the two differ by a few mm); ``lowest``: the height of the lowest of the foot's 3 points
  on those frames and where the head calls it down (0 when it stands on the ground), beside the ground truth's.

The contact probability weights the contact forces (paper eq. 8) and, with ``dynamics.contacts.ground``, the
height the feet are stood at; a head that cannot tell a contact from a swing gives both the same everywhere.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from scipy.stats import mannwhitneyu

sys.path.insert(0, str(Path(__file__).resolve().parent))
from learning_curve import _cpu  # noqa: E402
from run_args import add_runs_argument, run_dirs  # noqa: E402


def contact_scores(rho: np.ndarray, contacts: np.ndarray) -> dict:
    """rho, contacts (N,) per foot-frame -> the head's agreement with the ground truth (module docstring)."""
    down = contacts > 0.5
    said = rho > 0.5
    auc = mannwhitneyu(rho[down], rho[~down]).statistic / (down.sum() * (~down).sum()) if down.any() and (
        ~down).any() else float("nan")
    return {"contact rate": float(down.mean()), "rho in": float(rho[down].mean()), "rho out": float(rho[~down].mean()),
            "AUC": float(auc), "recall": float((said & down).sum() / max(down.sum(), 1)),
            "precision": float((said & down).sum() / max(said.sum(), 1))}


def foot_heights(system, tens: dict) -> dict:
    """The run's rollout on ``tens``: per foot-frame (frames 1..T-1, flattened) the head's rho, the ground
    truth's contact, the output's and the truth's mean and lowest foot-point heights (m)."""
    from osdbench.core.metrics import FOOT_POINTS

    subject = tens.get("bone_log_scale")
    system.eval()
    with torch.no_grad():
        out = system.rollout(tens["observation"], tens.get("valid"), subject)
        kp = system.keypoints(out["q"].float(), subject)
    b, t = kp.shape[:2]
    z = kp[:, 1:, FOOT_POINTS, 2].reshape(b, t - 1, 2, 3)
    z_gt = tens["keypoints"][:, 1:, FOOT_POINTS, 2].reshape(b, t - 1, 2, 3)
    flat = lambda x: x.reshape(-1).numpy()  # noqa: E731 - (B, T-1, 2) -> (N,)
    return {"rho": flat(torch.sigmoid(out["contact_logit"][:, 1:].float())), "contact": flat(tens["contacts"][:, 1:]),
            "mean": flat(z.mean(-1)), "lowest": flat(z.amin(-1)), "mean_gt": flat(z_gt.mean(-1)),
            "lowest_gt": flat(z_gt.amin(-1))}


def stance_scores(h: dict) -> dict:
    """The feet's heights over the ground truth's (mm) on its contact foot-frames, all and where rho > 0.5."""
    down, said = h["contact"] > 0.5, h["rho"] > 0.5
    mm = lambda x, m: float(1000 * x[m].mean()) if m.any() else float("nan")  # noqa: E731
    return {"float": mm(h["mean"] - h["mean_gt"], down), "float, head down": mm(h["mean"] - h["mean_gt"], down & said),
            "lowest": mm(h["lowest"], down), "lowest, head down": mm(h["lowest"], down & said),
            "truth's lowest": mm(h["lowest_gt"], down)}


def main() -> int:
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.outputs import markdown_table
    from osdbench.training.runner import load_system, run_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_runs_argument(ap)
    ap.add_argument("--out", default="reports/contact_diagnosis")
    a = ap.parse_args()
    torch.set_num_threads(2)
    rows = []
    for d in run_dirs(a.runs):
        system = load_system(d)
        if not system.dynamics.simulates:
            print(f"{d}: no contact head (a row without dynamics), skipped", file=sys.stderr)
            continue
        dm = MotionDataModule(run_config(d))
        dm.setup()
        h = foot_heights(system, dm.test_set.tensors)
        rows.append({"run": d, **contact_scores(h["rho"], h["contact"]), **stance_scores(h)})
        print({k: round(v, 3) if isinstance(v, float) else v for k, v in rows[-1].items()}, flush=True)
    df = pd.DataFrame(rows)
    dest = Path(a.out)
    dest.parent.mkdir(parents=True, exist_ok=True)
    df.round(4).to_csv(dest.with_suffix(".csv"), index=False)
    df["row"] = [str(Path(d).parent) for d in df["run"]]
    numeric = [c for c in df.columns if c not in ("run", "row")]
    per_row = df.groupby("row", sort=False)[numeric].mean()
    per_row.insert(0, "seeds", df.groupby("row", sort=False).size())
    show = per_row.reset_index()
    for c in ("contact rate", "rho in", "rho out", "AUC", "recall", "precision"):
        show[c] = show[c].round(3)
    for c in ("float", "float, head down", "lowest", "lowest, head down", "truth's lowest"):
        show[c] = show[c].round(1)
    cmd = "python tools/contact_diagnosis.py " + shlex.join(sys.argv[1:])
    lines = ["# Does the contact head know when a foot is down? (measured)", "",
             f"`{cmd}`; {_cpu()}. Each run over its own evaluation windows, frames 1..T-1, per foot-frame; the mean "
             "over each row's seeds (per run: the .csv). rho: the contact head's probability; `float`: the output's "
             "foot points over the ground truth's on its contact frames (mm, the mean of a foot's 3 points, pooled "
             "over foot-frames: the benchmark's `foot_float` averages each window first); "
             "`lowest`: the height of the foot's lowest point on those frames, and where the head says it is down "
             "(mm).",
             "",
             markdown_table(show), ""]
    dest.with_suffix(".md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
