"""``ukf_step/filterpy``: one predict + update of filterpy's UnscentedKalmanFilter on the 67-dim state."""

from __future__ import annotations

import numpy as np
import torch

from osdbench.jobs.bench.timing import median_time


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

    med, p95 = median_time(step, repeats, warmup)
    rows.append({"name": "ukf_step/filterpy", "size": "-", "batch": 1, "torch_threads": torch.get_num_threads(),
                 "unit": "ms/frame", "median": med * 1e3, "p95": p95 * 1e3})
