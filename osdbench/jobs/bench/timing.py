"""Timing and the analytical floor: medians after warm-up, thread counts, the machine's measured GEMM peak and read
bandwidth, FLOPs and weight bytes of a module's linear layers.
"""

from __future__ import annotations

import contextlib
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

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


def synchronize(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def median_time(fn, repeats: int, warmup: int, device: str = "cpu") -> tuple[float, float]:
    """Median and p95 wall time of ``fn()`` in seconds."""
    for _ in range(warmup):
        fn()
    synchronize(device)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        synchronize(device)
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
            med, _ = median_time(lambda: a @ b, 3 if self.quick else 10, 2, self.device)
            self._peak[key] = 2 * n**3 / med / 1e9
        return self._peak[key]

    def bandwidth_gbs(self, n_bytes: int) -> float:
        key = (torch.get_num_threads(), n_bytes)
        if key not in self._bw:
            x = torch.ones(max(n_bytes // 4, 1024), device=self.device)
            med, _ = median_time(lambda: x.sum(), 5 if self.quick else 30, 3, self.device)
            self._bw[key] = x.numel() * 4 / med / 1e9
        return self._bw[key]

    def floor(self, flops: float, n_bytes: float) -> dict:
        """Columns for a network row: per-frame FLOPs / bytes and the floor time in microseconds."""
        peak, bw = self.peak_gflops(), self.bandwidth_gbs(int(n_bytes))
        return {"flops_per_frame": flops, "weight_bytes_per_frame": n_bytes, "peak_gflops": peak,
                "bandwidth_gbs": bw, "floor_us": max(flops / peak, n_bytes / bw) / 1e3}


def with_floor_ratio(row: dict, us_per_frame: float) -> dict:
    if row.get("floor_us"):
        row["ratio"] = us_per_frame / row["floor_us"]
        if row.get("flops_per_frame"):
            row["achieved_gflops"] = row["flops_per_frame"] / us_per_frame / 1e3
    return row
