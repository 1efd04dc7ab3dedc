"""``osdbench bench``: timings to ``reports/bench.csv`` (median and p95 over repeats after warm-up).

Rows (``name``, ``size``, ``batch``, ``torch_threads``):

* ``online_latency/<filter>``: ms per frame of ``OnlineTracker.step`` at batch 1 (the full loop: priors,
  network, filter, dynamics) for each fusion filter at default and paper sizes, on one thread (the
  target: <= 5 ms on one core) and on every core; ``online_latency_compiled/...`` with ``compile=true``
  (``--compile``; ``setup_s`` is the compile time);
* ``online_step_part/<part>`` (``--parts parts``): one KalmanNet step split into network, priors, fk,
  dynamics and the rest, and ``non_network`` = the step minus the network (mean over repeats, batch 1,
  1 thread);
* ``network_precision/<format>`` (``--parts precision``): the paper-size network's linear layers (folded
  as the inference step reads them) one after another at batch 1, 1 thread, weights in float32 / float16 /
  bfloat16 / int8 (weight-only, per-row scales), floor = those bytes at the measured bandwidth;
  ``precision_mpjpe/<format>`` (with ``--precision-run RUN_DIR``): that trained run's test MPJPE with its
  linear weights rounded to each format (``delta_mm`` against float32);
* ``ukf_step/filterpy`` (``--parts ukf``): one predict + update of filterpy's UnscentedKalmanFilter on the
  67-dim state with identity models, one sequence (the cost a UKF gain source would add per frame);
* ``priors_M_h/threads<n>``: M(q) and h(q, qd) from Pinocchio in our coordinates, per sample vs batch
  size (1, 8, 64, 256);
* ``train_throughput/osdcap``: frames per second, forward + backward + optimizer step, batch 64
  (``train_throughput_compiled`` with ``--compile``);
* ``eval_throughput/<filter>``: frames per second of the non-learned rows;
* ``sweep_wall/ckf_ratios`` (``--sweep``): wall time of ``osdbench sweep ablation=ckf_ratios
  profile=default`` in a scratch directory;
* ``sweep_throughput/n_workers=1|auto`` (``--parts throughput``): trials per hour of the same sweep with
  short trainings (4 batches per epoch, one seed: 8 trials, 6 of them trained), one worker against one
  per core -- the scale-out figure, start-up costs included.

The analytical floor beside each network figure: ``flops_per_frame`` and ``weight_bytes_per_frame``
of its linear layers, the machine's limits measured here on the same thread count (``peak_gflops``:
a large float32 GEMM; ``bandwidth_gbs``: repeated reads of a buffer the size of the weights), the floor
``floor_us = max(flops / peak, bytes / bandwidth)`` per frame and ``ratio = measured / floor``. For the
priors the floor is Pinocchio's own ``crba`` + ``rnea`` per sample (so the ratio is our conversion
overhead). ``--parts online,priors`` reruns only those parts and keeps the CSV's other rows. With a
previous CSV (``--baseline``, default ``reports/bench_baseline.csv`` when present)
``reports/bench.md`` puts the two side by side. Targets are never asserted in tests: ``--quick`` only
has to produce the CSV.
"""

from __future__ import annotations

import contextlib
import os
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from osdbench.plumbing.config import compose
from osdbench.plumbing import outputs

KEYS = ["name", "size", "batch", "torch_threads"]


def machine(device: str) -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    if device == "cuda":
        device = f"cuda ({torch.cuda.get_device_name()})"
    from osdbench.training.runner import git_commit

    return {"cpu": cpu, "cores": os.cpu_count(), "torch": torch.__version__, "device": device,
            "commit": git_commit()}


@contextlib.contextmanager
def torch_threads(n: int):
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def _time(fn, repeats: int, warmup: int, device: str = "cpu") -> tuple[float, float]:
    """Median and p95 wall time of ``fn()`` in seconds."""
    for _ in range(warmup):
        fn()
    _sync(device)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        _sync(device)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.percentile(ts, 95))


# ---------------------------------------------------------------------------------------------
# analytical floor
# ---------------------------------------------------------------------------------------------
def linear_flops_and_bytes(module: torch.nn.Module, inference: bool = True) -> tuple[int, int]:
    """2 * in * out FLOPs and 4 * (in * out + out) weight bytes per application of every Linear / GRU cell.

    ``inference``: the layers with a symmetric fold (``symmetric_folds()``, osdbench/speed/symmetric_fold.py)
    count at their folded size, which is what a step outside autograd reads. (FLOPs: one multiply-add per
    weight and bias entry.)"""
    from osdbench.core import state
    from osdbench.speed.fused_heads import FusedHeads
    from osdbench.speed.symmetric_fold import SymmetricTail, weight_bytes

    folded = {}
    if inference:
        for m in module.modules():
            for fold, layer in getattr(m, "symmetric_folds", lambda: ())():
                if isinstance(fold, SymmetricTail):
                    folded[id(layer)] = {"tail": fold.n}
                elif isinstance(fold, FusedHeads) and layer.inertia_head is not None:  # stacked: same bytes
                    folded[id(layer.inertia_head)] = {"symmetrised_out": state.QD_DIM}
    flops = bytes_ = 0
    for m in module.modules():
        if isinstance(m, torch.nn.Linear):
            b = weight_bytes(m.in_features, m.out_features, **folded.get(id(m), {}))
            if m.bias is None:
                b -= 4 * m.out_features
            bytes_ += b
            flops += 2 * (b // 4)  # one multiply-add per weight
        elif isinstance(m, torch.nn.GRUCell):
            flops += 2 * 3 * m.hidden_size * (m.input_size + m.hidden_size)
            bytes_ += 4 * sum(p.numel() for p in m.parameters())
    return flops, bytes_


class MachineLimits:
    """Measured float32 GEMM peak and read bandwidth on the current thread count (cached)."""

    def __init__(self, device: str, quick: bool):
        self.device, self.quick = device, quick
        self._peak: dict = {}
        self._bw: dict = {}

    def peak_gflops(self) -> float:
        key = torch.get_num_threads()
        if key not in self._peak:
            n = 512 if self.quick else 2048
            a = torch.randn(n, n, device=self.device)
            b = torch.randn(n, n, device=self.device)
            med, _ = _time(lambda: a @ b, 3 if self.quick else 10, 2, self.device)
            self._peak[key] = 2 * n**3 / med / 1e9
        return self._peak[key]

    def bandwidth_gbs(self, n_bytes: int) -> float:
        key = (torch.get_num_threads(), n_bytes)
        if key not in self._bw:
            x = torch.ones(max(n_bytes // 4, 1024), device=self.device)
            med, _ = _time(lambda: x.sum(), 5 if self.quick else 30, 3, self.device)
            self._bw[key] = x.numel() * 4 / med / 1e9
        return self._bw[key]

    def floor(self, flops: float, n_bytes: float) -> dict:
        """Columns for a network row: per-frame FLOPs / bytes and the floor time in microseconds."""
        peak, bw = self.peak_gflops(), self.bandwidth_gbs(int(n_bytes))
        return {"flops_per_frame": flops, "weight_bytes_per_frame": n_bytes, "peak_gflops": peak,
                "bandwidth_gbs": bw, "floor_us": max(flops / peak, n_bytes / bw) / 1e3}


def _with_ratio(row: dict, us_per_frame: float) -> dict:
    if row.get("floor_us"):
        row["ratio"] = us_per_frame / row["floor_us"]
        if row.get("flops_per_frame"):
            row["achieved_gflops"] = row["flops_per_frame"] / us_per_frame / 1e3
    return row


# ---------------------------------------------------------------------------------------------
# the rows
# ---------------------------------------------------------------------------------------------
def _system(overrides, device):
    from osdbench.method.system import OSDSystem

    torch.manual_seed(0)
    return OSDSystem(compose(overrides)).eval().to(device)


def _observation(device, batch=()):
    obs = torch.zeros(*batch, 67, device=device)
    obs[..., 66] = 1.0
    obs[..., 2] = 0.85
    return obs


def bench_online(rows, sizes, threads, repeats, warmup, limits, device, compiled=False):
    from osdbench.method.system import OnlineTracker

    filters = ("kalmannet",) if compiled else ("kalmannet", "classical_kf", "none")
    for size in sizes:
        for filt in filters:
            t0 = time.perf_counter()
            system = _system([f"profile={size}", f"filter={filt}", "dynamics=pd_inertia_bias",
                              f"compile={str(compiled).lower()}"], device)
            tracker = OnlineTracker(system)
            obs = _observation(device)
            for _ in range(3):  # the first steps compile (compile=true)
                tracker.step(obs)
            setup = time.perf_counter() - t0
            med, p95 = _time(lambda: tracker.step(obs), repeats, warmup, device)
            flops, wbytes = linear_flops_and_bytes(system)
            row = {"name": f"online_latency{'_compiled' if compiled else ''}/{filt}", "size": size, "batch": 1,
                   "torch_threads": threads, "unit": "ms/frame", "median": med * 1e3, "p95": p95 * 1e3,
                   "setup_s": setup, **limits.floor(flops, wbytes)}
            rows.append(_with_ratio(row, med * 1e6))


#: (part, object attribute path, method): the components of one online step timed by ``bench_step_parts``
STEP_PARTS = (("network", "net", "forward"), ("network", "filter", "gain"),
              ("priors", "dynamics", "step_priors"),
              ("priors", "dynamics", "host_state"), ("fk", "fk", "forward"),
              ("dynamics", "dynamics", "velocity_update"))


def bench_step_parts(rows, sizes, repeats, warmup, device):
    """Where one online step's time goes (batch 1, 1 thread, KalmanNet): the wall time inside the network
    (OSDNet + gain), the priors (host copy + Pinocchio), forward kinematics and the dynamics' velocity
    update, each by wrapping the component's method with a timer; ``rest`` is the step minus those (state
    helpers, reset, filter update, features, module overhead). Wrapping adds ~1 us per call."""
    from osdbench.method.system import OnlineTracker

    for size in sizes:
        system = _system([f"profile={size}", "filter=kalmannet", "dynamics=pd_inertia_bias"], device)
        tracker = OnlineTracker(system)
        obs = _observation(device)
        spent = {part: 0.0 for part, _, _ in STEP_PARTS}
        patched = []  # (object, method name): the instance attributes that shadow the class's methods
        for part, attr, meth in STEP_PARTS:
            owner = getattr(system, attr)
            fn = getattr(owner, meth)

            def timed(*a, _fn=fn, _part=part, **k):
                t0 = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    spent[_part] += time.perf_counter() - t0

            patched.append((owner, meth))
            setattr(owner, meth, timed)
        try:
            for _ in range(warmup):
                tracker.step(obs)
            for k in spent:
                spent[k] = 0.0
            t0 = time.perf_counter()
            for _ in range(repeats):
                tracker.step(obs)
            total = (time.perf_counter() - t0) / repeats
        finally:
            for owner, meth in patched:
                if meth in vars(owner):
                    delattr(owner, meth)
        parts = {k: v / repeats for k, v in spent.items()}
        parts["rest"] = total - sum(parts.values())
        parts["non_network"] = total - parts["network"]  # the issue's <= 1 ms target: priors + fk + dynamics + rest
        parts["step"] = total
        for part, sec in parts.items():
            rows.append({"name": f"online_step_part/{part}", "size": size, "batch": 1, "torch_threads": 1,
                         "unit": "ms/frame", "median": sec * 1e3, "p95": float("nan")})


PRECISIONS = ("float32", "float16", "bfloat16", "int8")


def inference_linears(system) -> list[tuple[torch.Tensor, torch.Tensor | None]]:
    """(weight (out, in), bias) of every linear product a step outside autograd applies: folded where the
    layer has a symmetric fold, OSDNet's heads as their three stacked products (the GRU cell excluded:
    its 128-wide weights are 0.4 MB of the 29)."""
    from osdbench.speed import symmetric_fold
    from osdbench.speed.fused_heads import FusedHeads

    symmetric_fold.refresh(system)
    replaced: dict[int, list] = {}  # id(linear) -> what the inference path applies instead ([] = nothing)
    for m in system.modules():
        for fold, layer in getattr(m, "symmetric_folds", lambda: ())():
            if isinstance(fold, FusedHeads):
                w = fold._cache.value
                trunk = set(layer.trunk.modules())
                heads = [h for h in layer.modules() if isinstance(h, torch.nn.Linear) and h not in trunk]
                replaced.update({id(h): [] for h in heads})
                replaced[id(heads[0])] = [(w["w_e"], w["b_e"]), (w["w_f"], None), (w["w_2"], w["b_2"])]
            else:
                replaced[id(layer)] = [fold._cache.value]
    out = []
    for m in system.modules():
        if isinstance(m, torch.nn.Linear):
            out += replaced.get(id(m), [(m.weight.detach(), None if m.bias is None else m.bias.detach())])
    return out


def quantized_linear(weight: torch.Tensor, bias: torch.Tensor | None, fmt: str):
    """A batch-1 ``x -> W x + b`` with the weight stored in ``fmt`` (float32/16, bfloat16: cast; int8:
    symmetric per-output-row scales, ``torch._weight_int8pack_mm``), input and output float32; and the
    weight as the format rounds it, in float32 (for the accuracy check)."""
    if fmt == "int8":
        scale = (weight.abs().amax(1) / 127.0).clamp_min(1e-12)
        w8 = torch.round(weight / scale[:, None]).clamp(-127, 127).to(torch.int8)
        rounded = w8.float() * scale[:, None]

        def apply(x):
            y = torch._weight_int8pack_mm(x, w8, scale)
            return y if bias is None else y + bias
        return apply, rounded
    dtype = getattr(torch, fmt)
    w, b = weight.to(dtype).contiguous(), None if bias is None else bias.to(dtype)
    if fmt == "float32":
        return (lambda x: torch.nn.functional.linear(x, w, b)), weight
    return (lambda x: torch.nn.functional.linear(x.to(dtype), w, b).float()), w.float()


def bench_precision(rows, repeats, warmup, limits, run: str | None):
    """The paper-size network's linear layers, one after another at batch 1 on one thread, with the weights
    in each of :data:`PRECISIONS` (floor: those bytes at the measured bandwidth); with a trained ``run``,
    the MPJPE of its test split with every linear weight rounded to each format."""
    system = _system(["profile=paper", "filter=kalmannet", "dynamics=pd_inertia_bias"], "cpu")
    layers = inference_linears(system)
    for fmt in PRECISIONS:
        try:
            chain = [(quantized_linear(w, b, fmt)[0], torch.randn(1, w.shape[1])) for w, b in layers]
            chain[0][0](chain[0][1])
        except (RuntimeError, NotImplementedError) as e:  # a CPU build without that kernel
            print(f"bench: {fmt} weights unavailable here ({e})")
            continue
        med, p95 = _time(lambda: [f(x) for f, x in chain], repeats, warmup)
        itemsize = {"float32": 4, "float16": 2, "bfloat16": 2, "int8": 1}[fmt]
        n_bytes = sum(w.numel() * itemsize for w, _ in layers)
        row = {"name": f"network_precision/{fmt}", "size": "paper", "batch": 1, "torch_threads": 1,
               "unit": "ms/frame", "median": med * 1e3, "p95": p95 * 1e3,
               **limits.floor(sum(2 * w.numel() for w, _ in layers), n_bytes)}
        rows.append(_with_ratio(row, med * 1e6))
    if run:
        rows.extend(precision_accuracy(run))


def bench_ukf(rows, repeats, warmup):
    """One predict + update of filterpy's ``UnscentedKalmanFilter`` on the 67-dim state (identity process
    and measurement models, Merwe sigma points: 135 of them) for one sequence: the floor of a UKF gain
    source inside the loop, before any physics (why ``filter=ukf`` is not offered)."""
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    n = 67
    ukf = UnscentedKalmanFilter(dim_x=n, dim_z=n, dt=0.04, hx=lambda x: x, fx=lambda x, dt: x,
                                points=MerweScaledSigmaPoints(n, alpha=1e-3, beta=2.0, kappa=0.0))
    z = np.zeros(n)

    def step():
        ukf.predict()
        ukf.update(z)

    med, p95 = _time(step, repeats, warmup)
    rows.append({"name": "ukf_step/filterpy", "size": "-", "batch": 1, "torch_threads": torch.get_num_threads(),
                 "unit": "ms/frame", "median": med * 1e3, "p95": p95 * 1e3})


def precision_accuracy(run: str) -> list[dict]:
    """MPJPE (mm) of a trained run's test split with its linear weights as each format rounds them."""
    from omegaconf import OmegaConf

    from osdbench.data.datamodule import MotionDataModule
    from osdbench.training.evaluate import evaluate
    from osdbench.training.runner import load_system

    system = load_system(run)
    cfg = OmegaConf.load(Path(run) / "config.yaml")
    dm = MotionDataModule(cfg)
    dm.setup()
    linears = [m for m in system.modules() if isinstance(m, torch.nn.Linear)]
    originals = [m.weight.detach().clone() for m in linears]
    out, reference = [], None
    for fmt in PRECISIONS:
        with torch.no_grad():
            for m, w in zip(linears, originals):
                m.weight.copy_(quantized_linear(w, None, fmt)[1])
        mpjpe = float(evaluate(system, dm.test_set, metrics=("mpjpe",))[0]["mpjpe"].mean())
        reference = mpjpe if reference is None else reference
        out.append({"name": f"precision_mpjpe/{fmt}", "size": str(cfg.get("profile_name", "?")), "batch": 64,
                    "torch_threads": torch.get_num_threads(), "unit": "mm", "median": mpjpe, "p95": float("nan"),
                    "delta_mm": mpjpe - reference, "run": str(run)})
    with torch.no_grad():
        for m, w in zip(linears, originals):
            m.weight.copy_(w)
    return out


def pinocchio_only_us(char, q_pin, v_pin, a_pin) -> float:
    """Median microseconds per sample of the bare ``crba`` + ``rnea`` calls (the priors' floor)."""
    import pinocchio as pin

    data = char.model.createData()

    def run():
        for qp, vp, ap in zip(q_pin, v_pin, a_pin):
            pin.crba(char.model, data, qp)
            pin.rnea(char.model, data, qp, vp, ap)

    med, _ = _time(run, 20, 3)
    return med / len(q_pin) * 1e6


def bench_priors(rows, batches, repeats, warmup):
    from osdbench.core import state
    from osdbench.simulators.character import Character
    from osdbench.simulators.rigid_body import PriorsPool

    char = Character()
    rng = np.random.default_rng(0)
    q = np.zeros((64, 67))
    q[:, 66] = 1.0
    q[:, 6:66] = rng.uniform(-0.5, 0.5, (64, 60))
    floor = pinocchio_only_us(char, state.to_pinocchio_q(q), rng.normal(size=(64, 66)), rng.normal(size=(64, 66)))
    for threads in sorted({1, max(1, min(4, os.cpu_count() or 1))}):
        pool = PriorsPool(char, n_threads=threads)
        for b in batches:
            q = np.zeros((b, 67))
            q[:, 66] = 1.0
            q[:, 6:66] = rng.uniform(-0.5, 0.5, (b, 60))
            qd = rng.normal(size=(b, 66))
            med, p95 = _time(lambda: pool.mass_and_bias(q, qd), repeats, warmup)
            per = med / b * 1e6
            rows.append({"name": f"priors_M_h/threads{threads}", "size": "-", "batch": b,
                         "torch_threads": torch.get_num_threads(), "unit": "us/sample", "median": per,
                         "p95": p95 / b * 1e6, "floor_us": floor / threads, "ratio": per / (floor / threads)})


def _training_batch(module, b, window, device):
    g = torch.Generator().manual_seed(0)
    q = torch.zeros(b, window, 67)
    q[..., 66] = 1.0
    q[..., 2] = 0.85
    q[..., 6:66] = 0.1 * torch.randn(b, window, 60, generator=g)
    batch = {"q": q, "observation": q + 0.01 * torch.randn(q.shape, generator=g),
             "keypoints": module.system.fk(q).detach(), "contacts": torch.ones(b, window, 2)}
    return {k: v.to(device) for k, v in batch.items()}


def bench_training(rows, sizes, threads, repeats, warmup, window, limits, device, compiled=False):
    from osdbench.training.lightning_module import OSDModule

    for size in sizes:
        t0 = time.perf_counter()
        torch.manual_seed(0)
        cfg = compose([f"profile={size}", "filter=kalmannet", "dynamics=pd_inertia_bias",
                       f"compile={str(compiled).lower()}"])
        module = OSDModule(cfg).to(device)
        opt = torch.optim.Adamax(module.parameters(), lr=1e-4)
        b = 64
        batch = _training_batch(module, b, window, device)

        def step():
            opt.zero_grad()
            loss, _ = module._loss(batch)
            loss.backward()
            opt.step()

        step()  # compiles (compile=true)
        setup = time.perf_counter() - t0
        med, p95 = _time(step, repeats, warmup, device)
        flops, wbytes = linear_flops_and_bytes(module.system, inference=False)  # training reads every weight
        # forward + backward ~ 3x the forward FLOPs; weights read per frame at batch b: bytes / b (x 3 passes)
        row = {"name": f"train_throughput{'_compiled' if compiled else ''}/osdcap", "size": size, "batch": b,
               "torch_threads": threads, "unit": "frames/s", "median": b * window / med,
               "p95": b * window / p95, "setup_s": setup, **limits.floor(3 * flops, 3 * wbytes / b)}
        rows.append(_with_ratio(row, med / (b * window) * 1e6))


def bench_eval(rows, threads, repeats, warmup, window, device):
    for filt in ("none", "median", "gaussian", "kin_only_kf"):
        system = _system(["profile=default", f"filter={filt}", "dynamics=none"], device)
        obs = _observation(device, (64, window))
        med, p95 = _time(lambda: system.rollout(obs), repeats, warmup, device)
        rows.append({"name": f"eval_throughput/{filt}", "size": "default", "batch": 64, "torch_threads": threads,
                     "unit": "frames/s", "median": 64 * window / med, "p95": 64 * window / p95})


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


# ---------------------------------------------------------------------------------------------
def compare(current: pd.DataFrame, baseline: pd.DataFrame) -> pd.DataFrame:
    """Rows present in both, side by side, with the speed-up (higher is better for every unit)."""
    cur = current.astype({k: str for k in KEYS})
    base = baseline.astype({k: str for k in KEYS if k in baseline})
    if "torch_threads" not in baseline:  # first bench version: one thread count for the whole file
        base["torch_threads"] = str(baseline.get("torch_threads", pd.Series(["?"])).iloc[0])
    merged = base[KEYS + ["unit", "median"]].merge(cur[KEYS + ["median"]], on=KEYS, suffixes=("_before", "_after"))
    faster_is_lower = ~merged["unit"].isin(["frames/s"])
    merged["speedup"] = np.where(faster_is_lower, merged["median_before"] / merged["median_after"],
                                 merged["median_after"] / merged["median_before"])
    return merged


#: (row name, size, target ms) of issue 16 (KalmanNet, batch 1, one thread, median); its "default size <= 1.5 ms"
#: names no mode, so both the eager and the compiled row are held to it
TARGETS = (("online_latency/kalmannet", "paper", 3.0), ("online_latency_compiled/kalmannet", "paper", 2.5),
           ("online_latency/kalmannet", "default", 1.5), ("online_latency_compiled/kalmannet", "default", 1.5),
           ("online_step_part/non_network", "paper", 1.0), ("online_step_part/non_network", "default", 1.0))


def targets_table(df: pd.DataFrame) -> pd.DataFrame:
    """The latency targets beside this run's figures (rows at one thread)."""
    out = []
    for name, size, target in TARGETS:
        hit = df[(df["name"] == name) & (df["size"].astype(str) == size) & (df["torch_threads"].astype(str) == "1")]
        if len(hit):
            r = hit.iloc[0]
            out.append({"row": name, "size": size, "target_ms": target, "measured_ms": float(r["median"]),
                        "floor_ms": (float(r["floor_us"]) / 1e3 if "floor_us" in r and pd.notna(r["floor_us"])
                                     else np.nan),
                        "met": bool(r["median"] <= target), "cpu": r["cpu"]})
    return pd.DataFrame(out)


def write_markdown(df: pd.DataFrame, path: Path, comparison: pd.DataFrame | None, baseline_path: Path | None):
    cols = [c for c in ["name", "size", "batch", "torch_threads", "unit", "median", "p95", "floor_us", "ratio",
                        "setup_s", "delta_mm", "cpu", "commit"] if c in df]
    commits = sorted(df["commit"].dropna().astype(str).unique()) if "commit" in df else []
    commit = f", code `{'`, `'.join(commits)}`" if commits else ""
    lines = ["# osdbench bench", "", f"Machine: {df['cpu'].iloc[0]}, {df['cores'].iloc[0]} cores, torch "
             f"{df['torch'].iloc[0]}, device {df['device'].iloc[0]}{commit}. Generated by `osdbench bench`; "
             "median and p95 over repeats after warm-up. `floor_us`: analytical floor per frame (see "
             "`osdbench/jobs/bench.py`: weight bytes at the measured read bandwidth, or FLOPs at the measured GEMM "
             "peak, whichever is slower); `ratio` = measured / floor. Compare figures only within one run "
             "(one machine, one session); rows without a commit were kept from an earlier run (`--parts`).", ""]
    targets = targets_table(df)
    if len(targets):
        lines += ["## Latency targets (issue 16)", "", outputs.markdown_table(targets), ""]
    lines += ["## All rows", "", outputs.markdown_table(df[cols])]
    if comparison is not None and len(comparison):
        lines += ["", f"## Against `{baseline_path}`", "", outputs.markdown_table(comparison)]
    outputs.write_text(path, "\n".join(lines) + "\n")


PARTS = {  # part -> the row names it writes
    "online": ("online_latency/",),
    "compiled": ("online_latency_compiled/", "train_throughput_compiled/"),
    "precision": ("network_precision/", "precision_mpjpe/"),
    "ukf": ("ukf_step/",),
    "priors": ("priors_M_h/",),
    "eval": ("eval_throughput/",),
    "training": ("train_throughput/",),
    "sweep": ("sweep_wall/",),
    "throughput": ("sweep_throughput/",),
    "parts": ("online_step_part/",),
}
DEFAULT_PARTS = ("online", "parts", "priors", "eval", "training")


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

    from osdbench.training.runner import _device

    torch.set_grad_enabled(True)
    cfg = compose(overrides)
    selected = parse_parts(parts, compiled, sweep)
    device = _device(cfg)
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
