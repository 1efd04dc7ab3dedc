"""Why a classical-KF row is (un)stable across seeds: its gain against the physics' error growth per frame.

    python tools/ckf_stability.py [--ratios 0.01,1] [--seeds 0,1,2] [--runs-dir runs/ckf_stability]

Trains (or reuses) ``filter=classical_kf filter.ratio=R dynamics=pd_inertia_bias`` per ratio and seed on the
**validation** split (``osdbench.jobs.tune.validation_overrides``: the last training subject held out; the test
split is not used), then rolls each trained row over the validation windows and measures, per frame,

* the filtered keypoint error e_t and the prediction error p_{t+1} (the physics step from the filtered state
  of frame t, before the Kalman update), as mean world-frame keypoint distances over the 17 evaluation joints;
* the physics' error growth a = p_{t+1} / e_t (median and 90th percentile over frames and windows);
* the closed-loop factor (1 - k) a, with k the filter's steady-state gain (Q = R I ratio, K = k I, so every
  direction of the state has the same gain: the "spectrum" is one value). Below 1 an error shrinks from
  frame to frame; near or above 1 the loop relies on the physics' own tracking, which differs by seed.

Writes ``reports/ckf_stability.csv`` and prints the table (with the CPU name).
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from osdbench.core.metrics import EVAL
from osdbench.data.datamodule import MotionDataModule
from osdbench.filters.kalman import converged_fusion_gains
from osdbench.jobs.tune import validation_overrides
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose
from osdbench.training.runner import load_system, run, run_dir


def cpu_name() -> str:
    try:
        return next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "unknown CPU"


def growth(system, windows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(filtered error (N, T), prediction error (N, T), growth (N, T-2)) in metres over the evaluation joints."""
    t = windows.tensors
    with torch.no_grad():
        out = system.rollout(t["observation"].float(), t["valid"].float())
        gt = t["keypoints"].float()
        filtered = system.fk(out["q"]).reshape(gt.shape)
        predicted = system.fk(out["q_pred"]).reshape(gt.shape)
    e = (filtered - gt)[:, :, EVAL].norm(dim=-1).mean(-1)
    p = (predicted - gt)[:, :, EVAL].norm(dim=-1).mean(-1)
    return e.numpy(), p.numpy(), (p[:, 2:] / e[:, 1:-1].clamp(min=1e-4)).numpy()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ratios", default="0.01,1")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--runs-dir", default="runs/ckf_stability")
    ap.add_argument("--output", default="reports/ckf_stability.csv")
    a = ap.parse_args()
    torch.set_num_threads(1)
    held_out = validation_overrides(compose([]))
    rows = []
    windows = None
    for ratio in [float(r) for r in a.ratios.split(",")]:
        for seed in [int(s) for s in a.seeds.split(",")]:
            cfg = compose(["filter=classical_kf", f"filter.ratio={ratio:g}", "dynamics=pd_inertia_bias", f"seed={seed}",
                           f"runs_dir={a.runs_dir}", f"name=ckf_{ratio:g}", *held_out])
            result = run(cfg, progress=False, print_table=False)
            if windows is None:
                dm = MotionDataModule(cfg)
                dm.setup()
                windows = dm.test_set
            e, p, g = growth(load_system(run_dir(cfg)), windows)
            k = float(converged_fusion_gains(ratio)[-1])
            rows.append({"ratio": ratio, "seed": seed, "mpjpe": float(result["metrics"]["mpjpe"]["mean"]),
                         "steady_gain_k": k, "growth_median": float(np.median(g)),
                         "growth_p90": float(np.quantile(g, 0.9)), "closed_loop_median": (1 - k) * float(np.median(g)),
                         "closed_loop_p90": (1 - k) * float(np.quantile(g, 0.9)),
                         "filtered_err_mm": 1000 * float(e.mean()), "prediction_err_mm": 1000 * float(p.mean())})
    df = pd.DataFrame(rows)
    outputs.write_table(df, Path(a.output), index=False)
    summary = df.groupby("ratio").agg(mpjpe_mean=("mpjpe", "mean"), mpjpe_std=("mpjpe", "std"),
                                      k=("steady_gain_k", "first"), growth_median=("growth_median", "mean"),
                                      closed_loop_median=("closed_loop_median", "mean"),
                                      closed_loop_p90=("closed_loop_p90", "mean"))
    print(f"{cpu_name()}; validation split ({' '.join(held_out)}); default profile")
    print(df.round(3).to_string(index=False))
    print(summary.round(3).to_string())
    print(f"wrote {a.output}; {json.dumps({'runs_dir': a.runs_dir})}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
