"""``osdbench bench``: which parts run, and the CSV they write (the rows: the package's docstring)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import torch

from osdbench.jobs.bench.online import bench_online, bench_step_parts
from osdbench.jobs.bench.precision import bench_precision
from osdbench.jobs.bench.priors import bench_priors
from osdbench.jobs.bench.refine_e2e import bench_refine_end_to_end
from osdbench.jobs.bench.render import compare, write_markdown
from osdbench.jobs.bench.timing import MachineLimits, machine, torch_threads
from osdbench.jobs.bench.training import bench_eval, bench_refine, bench_sweep, bench_sweep_throughput, bench_training
from osdbench.jobs.bench.ukf import bench_ukf
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose

PARTS = {  # part -> the row names it writes
    "online": ("online_latency/",),
    "compiled": ("online_latency_compiled/", "train_throughput_compiled/"),
    "precision": ("network_precision/", "precision_mpjpe/"),
    "ukf": ("ukf_step/",),
    "priors": ("priors_M_h/",),
    "eval": ("eval_throughput/",),
    "refine": ("refine_throughput/",),
    "refine_e2e": ("refine_end_to_end/",),
    "training": ("train_throughput/",),
    "sweep": ("sweep_wall/",),
    "throughput": ("sweep_throughput/",),
    "parts": ("online_step_part/",),
}


DEFAULT_PARTS = ("online", "parts", "priors", "eval", "refine", "training")


def parse_parts(text: str | None, compiled: bool, sweep: bool) -> list[str]:
    parts = list(DEFAULT_PARTS) if text is None else [p.strip() for p in text.split(",") if p.strip()]
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise ValueError(f"bench --parts: unknown part(s) {', '.join(bad)}; valid: {', '.join(PARTS)}")
    parts += [p for p, on in (("compiled", compiled), ("sweep", sweep)) if on and p not in parts]
    return parts


def main(overrides: list[str], quick: bool = False, sweep: bool = False, output: str | None = None,
         compiled: bool = False, baseline: str | None = None, parts: str | None = None,
         precision_run: str | None = None) -> int:
    """Run the selected parts; with ``parts`` given, rows of the other parts already in the CSV are kept."""
    from tqdm.auto import tqdm

    from osdbench.training.runner import resolve_device

    torch.set_grad_enabled(True)
    cfg = compose(overrides)
    selected = parse_parts(parts, compiled, sweep)
    device = resolve_device(cfg)
    rows: list[dict] = []
    repeats, warmup = (5, 1) if quick else (100, 10)
    sizes = ["smoke"] if quick else ["default", "paper"]
    all_threads = torch.get_num_threads()
    limits = MachineLimits(device, quick)
    train_args = (2 if quick else 8, 1, 10 if quick else 50, limits, device)
    jobs = []  # (part, label, torch threads, gradients needed, work)
    for n in sorted({1, all_threads}):
        jobs.append(("online", f"online latency, {n} thread(s)", n, False,
                     lambda n=n: bench_online(rows, sizes, n, repeats, warmup, limits, device)))
    jobs.append(("parts", "online step split into its parts, 1 thread", 1, False,
                 lambda: bench_step_parts(rows, sizes, repeats * 3, warmup, device)))
    jobs.append(("compiled", "online latency, compiled, 1 thread", 1, False,
                 lambda: bench_online(rows, sizes, 1, repeats, warmup, limits, device, compiled=True)))
    jobs.append(("precision", "network weights in float32/16, bfloat16, int8, 1 thread", 1, False,
                 lambda: bench_precision(rows, repeats, warmup, limits, precision_run)))
    jobs.append(("ukf", "filterpy UKF step, 67-dim state", 1, False, lambda: bench_ukf(rows, repeats, warmup)))
    jobs.append(("priors", "rigid-body priors", all_threads, False,
                 lambda: bench_priors(rows, [1, 8] if quick else [1, 8, 64, 256], repeats, warmup)))
    jobs.append(("eval", "evaluation throughput", all_threads, False,
                 lambda: bench_eval(rows, all_threads, 2 if quick else 5, 1, 20 if quick else 50, device)))
    jobs.append(("refine", "refine's loop, the shipped model, 1 and 2 passes", all_threads, False,
                 lambda: bench_refine(rows, all_threads, 2 if quick else 3, 1, 50 if quick else 1000)))
    jobs.append(("refine_e2e", "osdbench refine as a command, end to end", all_threads, False,
                 lambda: bench_refine_end_to_end(rows, 1 if quick else 3)))
    jobs.append(("training", "training throughput", all_threads, True,
                 lambda: bench_training(rows, sizes, all_threads, *train_args)))
    jobs.append(("compiled", "training throughput, compiled", all_threads, True,
                 lambda: bench_training(rows, sizes, all_threads, *train_args, compiled=True)))
    jobs.append(("sweep", "ckf_ratios sweep (long)", all_threads, True, lambda: bench_sweep(rows, all_threads)))
    jobs.append(("throughput", "sweep throughput, 1 worker and one per core", 1, True,
                 lambda: bench_sweep_throughput(rows, quick)))
    jobs = [j for j in jobs if j[0] in selected]
    bar = tqdm(jobs, desc="bench", unit="part", disable=quick)
    for _, label, threads, grad, job in bar:
        bar.set_postfix_str(label)
        with torch_threads(threads), torch.set_grad_enabled(grad):
            job()
    df = pd.DataFrame(rows)
    for k, v in machine(device).items():
        df[k] = v
    # quick figures (CI sizes, few repeats) never replace the committed bench.csv, nor compare with its baseline
    path = Path(output) if output else Path(cfg.reports_dir) / ("bench_quick.csv" if quick else "bench.csv")
    if parts is not None and path.exists():  # keep what this run did not redo
        old = pd.read_csv(path, dtype={"commit": str})
        redone = tuple(prefix for p in selected for prefix in PARTS[p])
        df = pd.concat([old[~old["name"].astype(str).str.startswith(redone)], df], ignore_index=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    outputs.write_table(df, path, index=False, float_format="%.4g")
    base_path = Path(baseline) if baseline else Path(cfg.reports_dir) / "bench_baseline.csv"
    explicit = baseline is not None  # quick figures are compared only with a baseline the user names
    comparison = (compare(df, pd.read_csv(base_path))
                  if base_path.exists() and base_path != path and (explicit or not quick) else None)
    write_markdown(df, path.with_suffix(".md"), comparison, base_path if comparison is not None else None)
    with pd.option_context("display.width", 160, "display.max_columns", 12):
        print(df[[c for c in ["name", "size", "batch", "torch_threads", "unit", "median", "p95", "ratio"]
                  if c in df]].to_string(index=False))
        if comparison is not None:
            print(f"\nagainst {base_path}:")
            print(comparison.to_string(index=False))
    print(f"wrote {path} and {path.with_suffix('.md')}")
    return 0
