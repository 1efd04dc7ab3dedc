"""``online_latency/*`` and ``online_step_part/*``: the online tracker at batch 1, and one KalmanNet step split into
its parts.
"""

from __future__ import annotations

import functools
import time

import torch

from osdbench.jobs.bench.timing import linear_flops_and_bytes, median_time, with_floor_ratio
from osdbench.plumbing.config import compose


# ---------------------------------------------------------------------------------------------
# the rows
# ---------------------------------------------------------------------------------------------
def bench_system(overrides, device):
    from osdbench.method.system import OSDSystem

    torch.manual_seed(0)
    return OSDSystem.from_config(compose(overrides)).eval().to(device)


def rest_observation(device, batch=()):
    obs = torch.zeros(*batch, 67, device=device)
    obs[..., 66] = 1.0
    obs[..., 2] = 0.85
    return obs


#: online_latency/<label> -> the row's components: OSDCap, cKF, PD only (the physics) and QuaMo (dynamics=quamo)
ONLINE_ROWS = {"kalmannet": ("filter=kalmannet", "dynamics=pd_inertia_bias"),
               "classical_kf": ("filter=classical_kf", "dynamics=pd_inertia_bias"),
               "none": ("filter=none", "dynamics=pd_inertia_bias"),
               "quamo": ("filter=none", "dynamics=quamo")}


def bench_online(rows, sizes, threads, repeats, warmup, limits, device, compiled=False):
    from osdbench.method.tracker import OnlineTracker

    labels = ("kalmannet",) if compiled else tuple(ONLINE_ROWS)
    for size in sizes:
        for filt in labels:
            t0 = time.perf_counter()
            system = bench_system([f"profile={size}", *ONLINE_ROWS[filt], f"compile={str(compiled).lower()}"],
                                  device)
            tracker = OnlineTracker(system)
            obs = rest_observation(device)
            for _ in range(3):  # the first steps compile (compile=true)
                tracker.step(obs)
            setup = time.perf_counter() - t0
            med, p95 = median_time(lambda: tracker.step(obs), repeats, warmup, device)
            flops, wbytes = linear_flops_and_bytes(system)
            row = {"name": f"online_latency{'_compiled' if compiled else ''}/{filt}", "size": size, "batch": 1,
                   "torch_threads": threads, "unit": "ms/frame", "median": med * 1e3, "p95": p95 * 1e3,
                   "setup_s": setup, **limits.floor(flops, wbytes)}
            rows.append(with_floor_ratio(row, med * 1e6))


#: (part, object attribute path, method): the components of one online step timed by ``bench_step_parts``
STEP_PARTS = (("network", "net", "forward"), ("network", "filter", "gain"),
              ("priors", "dynamics.priors", "step"),
              ("priors", "dynamics.priors", "host_state"), ("fk", "fk", "forward"),
              ("dynamics", "dynamics", "velocity_update"))


def bench_step_parts(rows, sizes, repeats, warmup, device):
    """Where one online step's time goes (batch 1, 1 thread, KalmanNet): the wall time inside the network
    (OSDNet + gain), the priors (host copy + Pinocchio), forward kinematics and the dynamics' velocity
    update, each by wrapping the component's method with a timer; ``rest`` is the step minus those (state
    helpers, reset, filter update, features, module overhead). Wrapping adds ~1 us per call."""
    from osdbench.method.tracker import OnlineTracker

    for size in sizes:
        system = bench_system([f"profile={size}", "filter=kalmannet", "dynamics=pd_inertia_bias"], device)
        tracker = OnlineTracker(system)
        obs = rest_observation(device)
        spent = {part: 0.0 for part, _, _ in STEP_PARTS}
        patched = []  # (object, method name): the instance attributes that shadow the class's methods
        for part, attr, meth in STEP_PARTS:
            owner = functools.reduce(getattr, attr.split("."), system)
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
