"""How many optimizer steps does a row need? Validation metrics of PD-only and OSDCap against optimizer steps,
one training per row evaluated along the way (issue 28, item 2).

    python tools/learning_curve.py                                  # dataset=cmu, validation split, to 2000 steps
    python tools/learning_curve.py --steps 0,50,100 --rows "PD (only)" profile=smoke   # a quick look

Each row trains once with the default profile's recipe except its length: ``trainer.max_epochs`` is set so
the run reaches the last step of ``--steps``, the learning rate warms up over the profile's
``trainer.warmup_epochs`` and then stays (no milestone decay: a curve of one run, not of runs of each
length). At every listed step the current weights are rolled over the evaluation split
(``dataset.evaluate_on=val``: the validation subjects, never the test split) and scored. Writes
``<out>.csv``, ``<out>.md`` and ``<out>.png``; names the CPU and the thread count. Every figure is from this
run of this code.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import pandas as pd
import torch
from lightning.pytorch.callbacks import Callback

ROWS = {
    "PD (only)": ["filter=none", "dynamics=pd_inertia_bias"],
    "OSDCap": ["filter=kalmannet", "dynamics=pd_inertia_bias"],
    # the PD force M(q) a and the ground's support at the centre of mass (reports/physics_diagnosis_cmu.md)
    "PD (only) with M-scaled PD + COM support": ["filter=none", "dynamics=pd_mass_scaled"],
}
METRICS = ("mpjpe", "mpjpe_g", "grp", "pck", "gd", "skating")


def _slug(row: str) -> str:
    """A run-directory name for a row: letters, digits and underscores ("PD (only)" -> "PD_only")."""
    return "_".join("".join(ch if ch.isalnum() else " " for ch in row).split())


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def epoch_windows(dm):
    """Indices of the training windows one epoch of ``dm`` (a set-up MotionDataModule) runs over: all, or one
    observation draw's (``dataset.draw_schedule: per_epoch``)."""
    import numpy as np

    from osdbench.data.datamodule import draw_of_epoch

    ds = dm.train_set
    return draw_of_epoch(ds.draws, 0) if dm.draw_schedule == "per_epoch" else np.arange(len(ds))


class StepEvaluator(Callback):
    """At each global step of ``steps`` score the module's system on ``dataset`` (a WindowDataset) and keep the
    row; stops training after the last one."""

    def __init__(self, steps: list[int], dataset, batch_size: int, from_frame: int, row: str):
        self.steps, self.dataset, self.row = steps, dataset, row
        self.batch_size, self.from_frame = batch_size, from_frame
        self.records: list[dict] = []
        self.t0 = time.perf_counter()

    def score(self, system, step: int) -> None:
        from osdbench.training.evaluate import evaluate, summarize

        was_training = system.training
        df, _ = evaluate(system, self.dataset, batch_size=self.batch_size, from_frame=self.from_frame)
        system.train(was_training)
        m = summarize(df)
        self.records.append({"row": self.row, "step": step, "train_s": round(time.perf_counter() - self.t0, 1),
                             **{k: round(m[k]["mean"], 2) for k in METRICS if k in m}})
        print(f"{self.row} step {step}: " + ", ".join(f"{k} {self.records[-1].get(k)}" for k in METRICS),
              flush=True)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        step = int(trainer.global_step)
        if step in self.steps and not any(r["step"] == step for r in self.records):
            self.score(pl_module.system, step)
        if step >= self.steps[-1]:
            trainer.should_stop = True


def curve(row: str, steps: list[int], overrides: list[str], runs: Path) -> list[dict]:
    import lightning as L

    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose
    from osdbench.training.lightning_module import OSDModule
    from osdbench.training.runner import train

    base = compose(["dataset=cmu", "dataset.evaluate_on=val", *ROWS[row], *overrides])
    dm = MotionDataModule(base)
    dm.setup()
    per_epoch = math.ceil(len(epoch_windows(dm)) / int(base.trainer.batch_size))
    if base.trainer.limit_train_batches is not None and float(base.trainer.limit_train_batches) >= 1:
        per_epoch = min(per_epoch, int(base.trainer.limit_train_batches))
    epochs = max(1, math.ceil(steps[-1] / per_epoch))
    cfg = compose(["dataset=cmu", "dataset.evaluate_on=val", *ROWS[row], *overrides,
                   f"trainer.max_epochs={epochs}", f"trainer.milestones=[{epochs + 1}]",
                   f"name=learning_curve/{_slug(row)}"])
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    module = OSDModule(cfg)
    ev = StepEvaluator(steps, dm.test_set, int(cfg.trainer.batch_size), int(cfg.eval_from_frame), row)
    if 0 in steps:
        ev.score(module.system, 0)
    out = runs / cfg.name
    out.mkdir(parents=True, exist_ok=True)
    for f in (out / "checkpoints").glob("*.ckpt"):
        f.unlink()  # a curve always trains from the start
    train(cfg, module, dm, out, progress=False, observers=[ev])
    last = max(r["step"] for r in ev.records)
    if last < steps[-1]:  # the data ran out before the last listed step (rounding): score where it stopped
        ev.score(module.system, last)
    return ev.records


def reference(overrides: list[str]) -> dict:
    """The observation's metrics on the same evaluation split (the TRACE-like row: nothing trained)."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose
    from osdbench.training.evaluate import evaluate, summarize

    cfg = compose(["dataset=cmu", "dataset.evaluate_on=val", "filter=none", "dynamics=none", *overrides])
    dm = MotionDataModule(cfg)
    dm.setup()
    df, _ = evaluate(OSDSystem.from_config(cfg), dm.test_set, from_frame=int(cfg.eval_from_frame))
    m = summarize(df)
    return {"row": "observation (TRACE-like)", "step": 0, "train_s": 0.0,
            **{k: round(m[k]["mean"], 2) for k in METRICS if k in m}, "windows": len(df)}


def write_report(df: pd.DataFrame, ref: dict, out: Path, cmd: str, seconds: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from osdbench.plumbing.outputs import markdown_table

    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out.with_suffix(".csv"), index=False)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, metric, name in zip(axes, ("mpjpe", "grp"), ("MPJPE [mm]", "GRP [mm]")):
        for row, g in df.groupby("row", sort=False):
            ax.plot(g["step"], g[metric], marker="o", label=row)
        ax.axhline(ref[metric], color="k", ls="--", lw=1, label=ref["row"])
        ax.set_xlabel("optimizer steps")
        ax.set_ylabel(name)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)
    lines = ["# Learning curves (measured)", "",
             f"`{cmd}`: one training per row, scored on the validation split ({ref['windows']} windows) at each "
             f"listed step; {_cpu()}, 1 torch thread, {seconds:.0f} s. The observation on the same windows: "
             + ", ".join(f"{k} {ref[k]}" for k in METRICS) + ".", "",
             markdown_table(df), ""]
    out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated, of {', '.join(ROWS)}")
    ap.add_argument("--steps", default="0,25,50,100,200,400,800,1200,1600,2000")
    ap.add_argument("--runs-dir", default="runs")
    ap.add_argument("--out", default="reports/learning_curve")
    ap.add_argument("--from-csv", nargs="+", default=None, metavar="CSV",
                    help="no training: merge curves measured by earlier runs (rows side by side in processes)")
    ap.add_argument("overrides", nargs="*", help="config overrides (e.g. profile=smoke)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    steps = sorted({int(s) for s in a.steps.split(",")})
    rows = [r.strip() for r in a.rows.split(",") if r.strip()]
    unknown = [r for r in rows if r not in ROWS]
    if unknown:
        print(f"--rows: unknown row(s) {', '.join(unknown)}; known: {', '.join(ROWS)}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    if a.from_csv:
        df = pd.concat([pd.read_csv(p) for p in a.from_csv], ignore_index=True)
        seconds = float(df.groupby("row")["train_s"].max().max())  # the longest of the side-by-side runs
    else:
        df = pd.DataFrame([r for row in rows for r in curve(row, steps, list(a.overrides), Path(a.runs_dir))])
        seconds = time.perf_counter() - t0
    cmd = "python tools/learning_curve.py " + " ".join(sys.argv[1:])
    write_report(df, reference(list(a.overrides)), Path(a.out), cmd, seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
