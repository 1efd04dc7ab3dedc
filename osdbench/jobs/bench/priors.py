"""``priors_M_h/*``: Pinocchio's M and h in our coordinates against Pinocchio's own calls."""

from __future__ import annotations

import os

import numpy as np
import torch

from osdbench.jobs.bench.timing import median_time


def pinocchio_only_us(char, q_pin, v_pin, a_pin) -> float:
    """Median microseconds per sample of the bare ``crba`` + ``rnea`` calls (the priors' floor)."""
    import pinocchio as pin

    data = char.model.createData()

    def run():
        for qp, vp, ap in zip(q_pin, v_pin, a_pin):
            pin.crba(char.model, data, qp)
            pin.rnea(char.model, data, qp, vp, ap)

    med, _ = median_time(run, 20, 3)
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
            med, p95 = median_time(lambda: pool.mass_and_bias(q, qd), repeats, warmup)
            per = med / b * 1e6
            rows.append({"name": f"priors_M_h/threads{threads}", "size": "-", "batch": b,
                         "torch_threads": torch.get_num_threads(), "unit": "us/sample", "median": per,
                         "p95": p95 / b * 1e6, "floor_us": floor / threads, "ratio": per / (floor / threads)})
