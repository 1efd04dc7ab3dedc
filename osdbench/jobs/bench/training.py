"""``train_throughput/*``, ``eval_throughput/*``, ``sweep_wall/*``, ``sweep_throughput/*``."""

from __future__ import annotations

import time

import numpy as np
import torch

from osdbench.data.observation import dropout_mask
from osdbench.data.schema import held_source
from osdbench.jobs.bench.online import bench_system, rest_observation
from osdbench.jobs.bench.timing import linear_flops_and_bytes, median_time, with_floor_ratio
from osdbench.plumbing.config import compose


def training_batch(module, b, window, device, missing: float = 0.0):
    """A synthetic training batch of ``b`` windows; ``missing`` > 0: that share of frames unobserved, in the
    data's bursts (``valid``; the observation held there)."""
    g = torch.Generator().manual_seed(0)
    q = torch.zeros(b, window, 67)
    q[..., 66] = 1.0
    q[..., 2] = 0.85
    q[..., 6:66] = 0.1 * torch.randn(b, window, 60, generator=g)
    batch = {"q": q, "observation": q + 0.01 * torch.randn(q.shape, generator=g),
             "keypoints": module.system.fk(q).detach(), "contacts": torch.ones(b, window, 2)}
    if missing > 0:
        rng = np.random.default_rng(0)
        masks = [dropout_mask(rng, window, 25.0, missing, 5) for _ in range(b)]
        batch["valid"] = torch.tensor(np.stack(masks), dtype=torch.float32)
        batch["observation"] = torch.stack([o[held_source(m)] for o, m in zip(batch["observation"], masks)])
    return {k: v.to(device) for k, v in batch.items()}


#: the loops whose training step is timed: row name -> (OSDCap's overrides, share of frames missing)
TRAINING_LOOPS = {"osdcap": (["dynamics=pd_inertia_bias"], 0.0),
                  "osdcap_pd_mass_scaled": (["dynamics=pd_mass_scaled"], 0.0),
                  "osdcap_pd_mass_scaled_relative_damping": (
                      ["dynamics=pd_mass_scaled", "dynamics.control.damping=relative"], 0.0),
                  "osdcap_pd_mass_scaled_restart_50pct_missing": (
                      ["dynamics=pd_mass_scaled", "model.after_gap=restart"], 0.5),
                  "osdcap_lowest_foot_on_the_ground": (
                      ["dynamics=pd_inertia_bias", "dynamics.contacts.ground=lowest_foot"], 0.0),
                  "osdcap_contacts_from_the_observation": (
                      ["dynamics=pd_inertia_bias", "model.contact_prior=paper_rule",
                       "model.contact_prior_feet=observation", "dynamics.contacts.support=shared",
                       "dynamics.contacts.ground=contacts"], 0.0)}


def bench_training(rows, sizes, threads, repeats, warmup, window, limits, device, compiled=False):
    for size in sizes:
        for loop, (overrides, missing) in TRAINING_LOOPS.items():
            _bench_training_loop(rows, size, loop, overrides, missing, threads, repeats, warmup, window, limits,
                                 device, compiled)


def _bench_training_loop(rows, size, loop, overrides, missing, threads, repeats, warmup, window, limits, device,
                         compiled):
    """One ``train_throughput/<loop>`` row: OSDCap with ``overrides``, batch 64, one optimizer step timed, on
    a batch with ``missing`` of its frames unobserved."""
    from osdbench.training.lightning_module import OSDModule

    t0 = time.perf_counter()
    torch.manual_seed(0)
    cfg = compose([f"profile={size}", "filter=kalmannet", *overrides, f"compile={str(compiled).lower()}"])
    module = OSDModule(cfg).to(device)
    opt = torch.optim.Adamax(module.parameters(), lr=1e-4)
    b = 64
    batch = training_batch(module, b, window, device, missing)

    def step():
        opt.zero_grad()
        loss, _ = module._loss(batch)
        loss.backward()
        opt.step()

    step()  # compiles (compile=true)
    setup = time.perf_counter() - t0
    med, p95 = median_time(step, repeats, warmup, device)
    flops, wbytes = linear_flops_and_bytes(module.system, inference=False)  # training reads every weight
    # forward + backward ~ 3x the forward FLOPs; weights read per frame at batch b: bytes / b (x 3 passes)
    row = {"name": f"train_throughput{'_compiled' if compiled else ''}/{loop}", "size": size, "batch": b,
           "torch_threads": threads, "unit": "frames/s", "median": b * window / med,
           "p95": b * window / p95, "setup_s": setup, **limits.floor(3 * flops, 3 * wbytes / b)}
    rows.append(with_floor_ratio(row, med / (b * window) * 1e6))


def bench_eval(rows, threads, repeats, warmup, window, device):
    for filt in ("none", "median", "gaussian", "kin_only_kf"):
        system = bench_system(["profile=default", f"filter={filt}", "dynamics=none"], device)
        obs = rest_observation(device, (64, window))
        med, p95 = median_time(lambda: system.rollout(obs), repeats, warmup, device)
        rows.append({"name": f"eval_throughput/{filt}", "size": "default", "batch": 64, "torch_threads": threads,
                     "unit": "frames/s", "median": 64 * window / med, "p95": 64 * window / p95})


def bench_refine(rows, threads, repeats, warmup, frames):
    """``refine_throughput/default/passes=<n>``: frames per second of the shipped model's loop over one
    recording of ``frames`` frames as refine runs it (``two_pass.rollout``; the IK of joints input not
    included), forward only and forward and backward."""
    from osdbench.jobs.refine import load_row
    from osdbench.method import two_pass

    system = load_row("default")[0]
    obs = rest_observation("cpu", (1, frames))
    with torch.no_grad():
        for n in two_pass.PASSES:
            med, p95 = median_time(lambda n=n: two_pass.rollout(system, obs, passes=n), repeats, warmup)
            rows.append({"name": f"refine_throughput/default/passes={n}", "size": "shipped", "batch": 1,
                         "torch_threads": threads, "unit": "frames/s", "median": frames / med, "p95": frames / p95})


def bench_sweep(rows, threads):
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "osdbench.cli", "sweep", "ablation=ckf_ratios", "profile=default",
                        f"runs_dir={tmp}/runs", f"reports_dir={tmp}/reports", f"cache_dir={tmp}/cache",
                        "--no-progress"], check=True)
        wall = time.perf_counter() - t0
    rows.append({"name": "sweep_wall/ckf_ratios", "size": "default", "batch": "-", "torch_threads": threads,
                 "unit": "s", "median": wall, "p95": wall})


def bench_sweep_throughput(rows, quick: bool):
    """Trials per hour of a short ckf_ratios sweep at n_workers=1 and auto (fresh scratch directories)."""
    import subprocess
    import sys
    import tempfile

    from osdbench.jobs.sweep import usable_cores

    short = ["profile=smoke", "trainer.limit_train_batches=2"] if quick else [
        "profile=default", "trainer.limit_train_batches=4"]
    with tempfile.TemporaryDirectory() as cache:  # the dataset cache, built once, outside the timing
        cli = [sys.executable, "-m", "osdbench.cli"]
        subprocess.run([*cli, "data", "build", *short, f"cache_dir={cache}"], check=True, capture_output=True)
        for workers in ("1", "auto"):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                subprocess.run([*cli, "sweep", "ablation=ckf_ratios", *short, "seeds=[0]", f"n_workers={workers}",
                                f"runs_dir={tmp}/runs", f"reports_dir={tmp}/reports", f"cache_dir={cache}",
                                "--no-progress"], check=True, capture_output=True)
                wall = time.perf_counter() - t0
            n = usable_cores() if workers == "auto" else 1
            rows.append({"name": f"sweep_throughput/n_workers={workers}", "size": short[0].split("=")[1],
                         "batch": "-", "torch_threads": 1, "unit": "trials/h", "median": 8 * 3600 / wall,
                         "p95": 8 * 3600 / wall, "setup_s": wall, "workers": n})
