"""``network_precision/*`` and ``precision_mpjpe/*``: the network's linear layers in reduced-precision formats, and a
trained run's MPJPE with its weights rounded to each.
"""

from __future__ import annotations

from pathlib import Path

import torch

from osdbench.jobs.bench.online import bench_system
from osdbench.jobs.bench.timing import median_time, with_floor_ratio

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
    system = bench_system(["profile=paper", "filter=kalmannet", "dynamics=pd_inertia_bias"], "cpu")
    layers = inference_linears(system)
    for fmt in PRECISIONS:
        try:
            chain = [(quantized_linear(w, b, fmt)[0], torch.randn(1, w.shape[1])) for w, b in layers]
            chain[0][0](chain[0][1])
        except (RuntimeError, NotImplementedError) as e:  # a CPU build without that kernel
            print(f"bench: {fmt} weights unavailable here ({e})")
            continue
        med, p95 = median_time(lambda: [f(x) for f, x in chain], repeats, warmup)
        itemsize = {"float32": 4, "float16": 2, "bfloat16": 2, "int8": 1}[fmt]
        n_bytes = sum(w.numel() * itemsize for w, _ in layers)
        row = {"name": f"network_precision/{fmt}", "size": "paper", "batch": 1, "torch_threads": 1,
               "unit": "ms/frame", "median": med * 1e3, "p95": p95 * 1e3,
               **limits.floor(sum(2 * w.numel() for w, _ in layers), n_bytes)}
        rows.append(with_floor_ratio(row, med * 1e6))
    if run:
        rows.extend(precision_accuracy(run))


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
