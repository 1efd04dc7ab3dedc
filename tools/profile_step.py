"""Where one training step's time goes: OSDCap (KalmanNet + PD + inertia bias), one optimizer step, by part.

    python tools/profile_step.py [--sizes default paper] [--batch 32] [--window 50] [--out PATH]

Runs ``torch.profiler`` over a few steps (after warm-up) of the module the trainer builds, with each part of
the loop's step labelled by a ``record_function`` range put around the system's own methods on this instance
(the package itself carries no profiling code). A range's time is its self-inclusive CPU time, children
included, so the parts below sum to the forward; the backward is autograd's engine (every
``autograd::engine`` op), the optimizer step Adamax's. "other forward" is what the forward spends outside the
named parts (the loop's bookkeeping, the loss). One thread, as the sweeps' workers.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import torch

#: label -> (the object's attribute path on the module, the method) of each part, in the order of the method
PARTS = (
    ("predict (eq. 4)", "system.dynamics.integrator", "predict"),
    ("rigid-body priors (Pinocchio)", "system.dynamics.priors", "step"),
    ("forward kinematics", "system.fk", "forward"),
    ("network (OSDNet)", "system.net", "forward"),
    ("gain (KalmanNet)", "system.filter", "gain"),
    ("contact model", "system.dynamics.contacts", "force"),
    ("velocity update (PD, forward dynamics)", "system.dynamics", "velocity_update"),
)
BACKWARD, OPTIMIZER, FORWARD = "backward", "optimizer (Adamax)", "forward (loss)"


def _attr(obj, path: str):
    for name in path.split("."):
        obj = getattr(obj, name)
    return obj


def label(module) -> None:
    """Wrap each part of :data:`PARTS` of this module instance in a ``record_function`` range."""
    for name, path, method in PARTS:
        owner = _attr(module, path)
        inner = getattr(owner, method)

        def wrapped(*a, _inner=inner, _name=name, **k):
            with torch.profiler.record_function(_name):
                return _inner(*a, **k)
        setattr(owner, method, wrapped)


def profile(size: str, batch: int, window: int, steps: int = 3) -> dict:
    from osdbench.jobs.bench.training import training_batch
    from osdbench.plumbing.config import compose
    from osdbench.training.lightning_module import OSDModule

    torch.manual_seed(0)
    module = OSDModule(compose([f"profile={size}", "filter=kalmannet", "dynamics=pd_inertia_bias"]))
    opt = torch.optim.Adamax(module.parameters(), lr=1e-4)
    data = training_batch(module, batch, window, "cpu")
    label(module)

    def step():
        with torch.profiler.record_function(FORWARD):
            loss, _ = module._loss(data)
        opt.zero_grad()
        with torch.profiler.record_function(BACKWARD):
            loss.backward()
        with torch.profiler.record_function(OPTIMIZER):
            opt.step()

    step()
    step()
    t0 = time.perf_counter()
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    wall = (time.perf_counter() - t0) / steps
    totals = defaultdict(float)
    for evt in prof.key_averages():
        if evt.key in {p[0] for p in PARTS} | {BACKWARD, OPTIMIZER, FORWARD}:
            totals[evt.key] += evt.cpu_time_total / 1e6 / steps
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    plain = (time.perf_counter() - t0) / steps
    ops = sum(e.count for e in prof.key_averages() if not e.key.startswith(("autograd", "Optimizer"))
              and e.key not in totals) / steps
    return {"size": size, "batch": batch, "window": window, "wall": wall, "plain": plain, "totals": dict(totals),
            "frames_per_s": batch * window / plain, "ops_per_step": ops,
            "params": sum(p.numel() for p in module.parameters())}


def table(results: list[dict], cpu: str, commit: str) -> str:
    lines = [f"One training step of OSDCap (KalmanNet + PD + inertia bias), batch x window frames, one thread, "
             f"{cpu}, code `{commit}` (`python tools/profile_step.py`): seconds per step by part (profiled; the "
             "profiler's own overhead is in the \"profiled\" line, the unprofiled step below it).", ""]
    head = "| part | " + " | ".join(f"{r['size']} ({r['batch']} x {r['window']})" for r in results) + " |"
    lines += [head, "|---" * (len(results) + 1) + "|"]
    names = [p[0] for p in PARTS]
    for name in names:
        lines.append(f"| {name} | " + " | ".join(
            f"{r['totals'].get(name, 0):.3f} ({r['totals'].get(name, 0) / r['totals'][FORWARD]:.0%} of fwd)"
            for r in results) + " |")
    lines.append("| other forward (loop bookkeeping, features, update, loss) | " + " | ".join(
        f"{r['totals'][FORWARD] - sum(r['totals'].get(n, 0) for n in names):.3f}" for r in results) + " |")
    for key in (FORWARD, BACKWARD, OPTIMIZER):
        lines.append(f"| **{key}** | " + " | ".join(f"{r['totals'].get(key, 0):.3f}" for r in results) + " |")
    lines.append("| step, profiled | " + " | ".join(f"{r['wall']:.3f}" for r in results) + " |")
    lines.append("| **step, unprofiled** | " + " | ".join(f"{r['plain']:.3f}" for r in results) + " |")
    lines.append("| frames / s (unprofiled) | " + " | ".join(f"{r['frames_per_s']:,.0f}" for r in results) + " |")
    lines.append("| torch ops a step (forward and backward dispatched) | " + " | ".join(
        f"{r['ops_per_step']:,.0f}" for r in results) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["default", "paper"])
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--window", type=int, default=50)
    ap.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from osdbench.jobs.bench.timing import machine
    from osdbench.training.runner import git_commit

    results = [profile(s, args.batch, args.window) for s in args.sizes]
    text = table(results, machine("cpu")["cpu"], git_commit())
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
