"""``osdbench bench``: timings to ``reports/bench.csv`` (median and p95 over repeats after warm-up).

Rows (``name``, ``size``, ``batch``): online latency per frame (``OnlineTracker.step``, full loop) for
each fusion filter at default and paper sizes; rigid-body priors per frame vs batch size (1, 8, 64,
256); training throughput (frames/s, forward + backward, batch 64); evaluation throughput of the
non-learned rows; optionally the wall time of the default ``ckf_ratios`` sweep (``--sweep``).

Beside each network figure: the analytical floor, FLOPs and bytes of weights touched per frame, so the
CSV shows what the measured time is against (``flops_per_frame``, ``weight_bytes_per_frame``,
``achieved_gflops``). Targets are never asserted in tests: ``--quick`` only has to produce the CSV.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from osdbench.config import compose


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "torch_threads": torch.get_num_threads(),
            "torch": torch.__version__, "device": "cpu"}


def _time(fn, repeats: int, warmup: int) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.percentile(ts, 95))


def linear_flops_and_bytes(module: torch.nn.Module) -> tuple[int, int]:
    """2 * in * out FLOPs and 4 * (in * out + out) weight bytes per application of every Linear / GRU cell."""
    flops = bytes_ = 0
    for m in module.modules():
        if isinstance(m, torch.nn.Linear):
            flops += 2 * m.in_features * m.out_features
            bytes_ += 4 * (m.weight.numel() + (m.bias.numel() if m.bias is not None else 0))
        elif isinstance(m, torch.nn.GRUCell):
            flops += 2 * 3 * m.hidden_size * (m.input_size + m.hidden_size)
            bytes_ += 4 * sum(p.numel() for p in m.parameters())
    return flops, bytes_


def _system(overrides):
    from osdbench.system import OSDSystem

    torch.manual_seed(0)
    return OSDSystem(compose(overrides)).eval()


def bench_online(rows, sizes, repeats, warmup):
    from osdbench.system import OnlineTracker

    for size in sizes:
        for filt in ("kalmannet", "classical_kf", "none"):
            system = _system([f"profile={size}", f"filter={filt}", "dynamics=pd_inertia_bias"])
            tracker = OnlineTracker(system)
            obs = torch.zeros(67)
            obs[66] = 1.0
            obs[2] = 0.85
            tracker.step(obs)
            med, p95 = _time(lambda: tracker.step(obs), repeats, warmup)
            flops, wbytes = linear_flops_and_bytes(system)
            rows.append({"name": f"online_latency/{filt}", "size": size, "batch": 1, "unit": "ms/frame",
                         "median": med * 1e3, "p95": p95 * 1e3, "flops_per_frame": flops,
                         "weight_bytes_per_frame": wbytes, "achieved_gflops": flops / med / 1e9})


def bench_priors(rows, batches, repeats, warmup):
    from osdbench.simulators.character import Character
    from osdbench.simulators.rigid_body import PriorsPool

    char = Character()
    rng = np.random.default_rng(0)
    for threads in sorted({1, max(1, min(4, os.cpu_count() or 1))}):
        pool = PriorsPool(char, n_threads=threads)
        for b in batches:
            q = np.zeros((b, 67))
            q[:, 66] = 1.0
            q[:, 6:66] = rng.uniform(-0.5, 0.5, (b, 60))
            qd = rng.normal(size=(b, 66))
            med, p95 = _time(lambda: pool.mass_and_bias(q, qd), repeats, warmup)
            rows.append({"name": f"priors_M_h/threads{threads}", "size": "-", "batch": b,
                         "unit": "us/sample", "median": med / b * 1e6, "p95": p95 / b * 1e6})


def bench_training(rows, sizes, repeats, warmup, window):
    from osdbench.lightning_module import OSDModule

    for size in sizes:
        cfg = compose([f"profile={size}", "filter=kalmannet", "dynamics=pd_inertia_bias"])
        module = OSDModule(cfg)
        opt = torch.optim.Adamax(module.parameters(), lr=1e-4)
        b = 64
        rng = torch.Generator().manual_seed(0)
        q = torch.zeros(b, window, 67)
        q[..., 66] = 1.0
        q[..., 2] = 0.85
        q[..., 6:66] = 0.1 * torch.randn(b, window, 60, generator=rng)
        batch = {"q": q, "observation": q + 0.01 * torch.randn(q.shape, generator=rng),
                 "keypoints": module.system.fk(q).detach(), "contacts": torch.ones(b, window, 2)}

        def step():
            opt.zero_grad()
            loss, _ = module._loss(batch)
            loss.backward()
            opt.step()

        med, p95 = _time(step, repeats, warmup)
        flops, wbytes = linear_flops_and_bytes(module.system)
        rows.append({"name": "train_throughput/osdcap", "size": size, "batch": b, "unit": "frames/s",
                     "median": b * window / med, "p95": b * window / p95,
                     "flops_per_frame": 3 * flops, "weight_bytes_per_frame": wbytes,
                     "achieved_gflops": 3 * flops * b * window / med / 1e9})


def bench_eval(rows, repeats, warmup, window):
    for filt in ("none", "median", "gaussian", "kin_only_kf"):
        system = _system(["profile=default", f"filter={filt}", "dynamics=none"])
        obs = torch.zeros(64, window, 67)
        obs[..., 66] = 1.0
        med, p95 = _time(lambda: system.rollout(obs), repeats, warmup)
        rows.append({"name": f"eval_throughput/{filt}", "size": "default", "batch": 64, "unit": "frames/s",
                     "median": 64 * window / med, "p95": 64 * window / p95})


def bench_sweep(rows):
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "osdbench.cli", "sweep", "ablation=ckf_ratios", "profile=default",
                        f"runs_dir={tmp}/runs", f"reports_dir={tmp}/reports", "--no-progress"], check=True)
        wall = time.perf_counter() - t0
    rows.append({"name": "sweep_wall/ckf_ratios", "size": "default", "batch": "-", "unit": "s",
                 "median": wall, "p95": wall})


def main(overrides: list[str], quick: bool = False, sweep: bool = False, output: str | None = None) -> int:
    torch.set_grad_enabled(True)
    cfg = compose(overrides)
    rows: list[dict] = []
    repeats, warmup = (5, 1) if quick else (50, 5)
    sizes = ["smoke"] if quick else ["default", "paper"]
    with torch.no_grad():
        bench_online(rows, sizes, repeats, warmup)
        bench_priors(rows, [1, 8] if quick else [1, 8, 64, 256], repeats, warmup)
        bench_eval(rows, 2 if quick else 5, 1, 20 if quick else 50)
    bench_training(rows, sizes, 2 if quick else 5, 1, 10 if quick else 50)
    if sweep:
        bench_sweep(rows)
    df = pd.DataFrame(rows)
    for k, v in machine().items():
        df[k] = v
    path = Path(output) if output else Path(cfg.reports_dir) / "bench.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, index=False, float_format="%.4g")
    with pd.option_context("display.width", 160, "display.max_columns", 12):
        print(df[["name", "size", "batch", "unit", "median", "p95"]].to_string(index=False))
    print(f"wrote {path}")
    return 0
