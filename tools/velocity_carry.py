"""Does the fusing loop's physics prediction carry the motion, and does its PD explain why not? (issue 28)

    python tools/velocity_carry.py --runs runs/velocity_carry-default/*/seed0
    python tools/velocity_carry.py --runs runs/check/base/seed0 --windows 64 --out /tmp/carry

In a fusing row the PD pulls the prediction q_{t+1|t} toward the filtered state q_{t+1|t+1}, and the velocity
it ends the frame with is what the next prediction integrates. For each trained run folder this rolls the
first ``--windows`` of its evaluation windows (its own config: data, split, row) and records, per block of
frames of the window:

* ``measured``: the prediction's root step q_{t|t-1} - q_{t-1|t-1} (x, y) regressed on the ground truth's step
  (1: the prediction moves with the true velocity, 0: it stands);
* ``model``: the same for the loop's root-translation recursion on one axis, a unit mass, a target moving at
  a constant velocity, with the run's own mean gains: x_p = x_f + u dt, x_f' = x_p + K (y' - x_p), then the
  integrator's sub-steps from x_p toward x_f' under u' = u + h (kp e - kd (u - ref)), ref = 0 (``absolute``
  damping) or (x_f' - x_f) / dt (``relative``; ``relative_root`` counts as relative here). Its steady state
  with one sub-step is a / (1 + a) of the velocity, a = kp dt / kd, under absolute damping and all of it under
  relative damping (``tests/test_dynamics_parts.py`` checks the loop's own integrator against that);
* the run's mean root-translation gains kp, kd (x, y), the gain K's root diagonal (x, y) and a = kp dt / kd.

The recursion ignores the body's coupling through M^-1, the contact forces and the observation's noise: where
it matches the measured column, the PD law and the damping are the explanation. Writes ``<out>.md`` and
``<out>.csv``; names the CPU. Every figure is from this run of this code.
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
from root_diagnosis import regression_slope  # noqa: E402

BLOCKS = ((1, 5), (5, 10), (10, 20), (20, 30), (30, 40), (40, 49))


def carried_by_recursion(kp: float, kd: float, k: float, relative: bool, dt: float, substeps: int,
                         reevaluate: bool, frames: int) -> np.ndarray:
    """The fraction (frames - 1,) of a constant velocity that the prediction of frame t carries, t = 1 ..
    frames - 1, for the one-axis unit-mass recursion described in the module docstring, started at rest on
    the target."""
    x_f, u, speed, h = 0.0, 0.0, 1.0, dt / substeps
    carried = np.empty(frames - 1)
    for t in range(1, frames):
        x_p = x_f + u * dt
        carried[t - 1] = u / speed
        x_new = x_p + k * (speed * dt * t - x_p)
        ref = (x_new - x_f) / dt if relative else 0.0
        pos, err = x_p, x_new - x_p
        for _ in range(substeps):
            if reevaluate:
                err = x_new - pos
            u = u + h * (kp * err - kd * (u - ref))
            pos = pos + h * u
        x_f = x_new
    return carried


def block_means(per_step: np.ndarray) -> list[float]:
    """Means of a per-step series (T - 1,) over ``BLOCKS`` (frames a .. b of the window)."""
    return [float(per_step[a - 1:b].mean()) for a, b in BLOCKS]


def measured_carry(q: torch.Tensor, q_pred: torch.Tensor, q_gt: torch.Tensor) -> list[float]:
    """The prediction's root step (x, y) regressed on the truth's over each block; q, q_pred, q_gt (B, T, 67)."""
    from osdbench.core import state

    pred = (state.root_position(q_pred[:, 1:]) - state.root_position(q[:, :-1]))[..., :2]
    true = (state.root_position(q_gt[:, 1:]) - state.root_position(q_gt[:, :-1]))[..., :2]
    return [regression_slope(pred[:, a - 1:b], true[:, a - 1:b]) for a, b in BLOCKS]


def diagnose(run_dir: str, n: int) -> dict:
    from osdbench.core import state
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.training.runner import load_system, run_config

    cfg = run_config(run_dir)
    system = load_system(run_dir).eval()
    if not system.filter.fuses:  # a tracking row's PD starts at q_t toward the observation: another recursion
        raise SystemExit(f"{run_dir}: filter={cfg.filter.name} does not fuse; this diagnosis is for fusing rows "
                         "(a Kalman gain: filter=kalmannet or classical_kf)")
    dm = MotionDataModule(cfg)
    dm.setup()
    tens = dm.test_set.tensors
    gains = []
    hook = system.dynamics.gains.register_forward_hook(lambda _m, _i, out: gains.append(out))
    subject = tens["bone_log_scale"][:n] if "bone_log_scale" in tens else None
    valid = tens["valid"][:n] if "valid" in tens else None
    with torch.no_grad():
        out = system.rollout(tens["observation"][:n], valid, subject)
    hook.remove()
    kp = torch.stack([g[0] for g in gains])[..., state.QD_ROOT_LIN][..., :2].mean().item()
    kd = torch.stack([g[1] for g in gains])[..., state.QD_ROOT_LIN][..., :2].mean().item()
    k = state.root_position(out["k_diag"])[:, 1:, :2].mean().item() if out.get("k_diag") is not None else 1.0
    dyn = cfg.dynamics
    integ = dyn.integration
    model = carried_by_recursion(kp, kd, k, dyn.control.get("damping", "absolute") != "absolute", system.dt,
                                 int(integ.substeps), integ.substep_error == "reevaluate",
                                 tens["observation"].shape[1])
    row = {"run": run_dir, "damping": dyn.control.get("damping", "absolute"), "kp": kp, "kd": kd, "k_root": k,
           "a": kp * system.dt / kd}
    for (a, b), meas, mod in zip(BLOCKS, measured_carry(out["q"], out["q_pred"], tens["q"][:n]), block_means(model)):
        row[f"measured {a}-{b}"] = meas
        row[f"model {a}-{b}"] = mod
    return row


def main() -> int:
    from osdbench.plumbing.outputs import markdown_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", required=True, metavar="RUN_DIR", help="trained fusing-row run folders")
    ap.add_argument("--windows", type=int, default=200, help="evaluation windows rolled (the first N)")
    ap.add_argument("--out", default="reports/velocity_carry_diagnosis")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for d in args.runs:
        rows.append(diagnose(d, args.windows))
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in rows[-1].items()}, flush=True)
    df = pd.DataFrame(rows).round(3)
    dest = Path(args.out)
    dest.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(dest.with_suffix(".csv"), index=False)
    cmd = "python tools/velocity_carry.py " + " ".join(sys.argv[1:])
    gains = df[["run", "damping", "kp", "kd", "a", "k_root"]]
    carry = df[["run", *[c for c in df.columns if c.startswith(("measured", "model"))]]]
    lines = ["# What the fusing loop's prediction carries of the root's motion (measured, and the PD's recursion)", "",
             f"`{cmd}`; the first {args.windows} evaluation windows of each run; {_cpu()}, 1 torch thread.", "",
             "## The runs' mean root-translation gains (x, y) and the gain K's root diagonal", "",
             markdown_table(gains), "",
             "## Carried fraction of the true root step, per block of frames of the window", "",
             "`measured`: the prediction's step regressed on the ground truth's; `model`: the one-axis unit-mass "
             "recursion with the run's mean gains on a constant velocity (tools/velocity_carry.py).", "",
             markdown_table(carry), ""]
    dest.with_suffix(".md").write_text("\n".join(lines))
    print(f"wrote {dest.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
