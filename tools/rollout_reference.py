"""Behaviour-preservation check for refactors: a 12-frame rollout of every ablation row, before vs after.

    python tools/rollout_reference.py write /tmp/rollouts.pt     # on the code before the change
    python tools/rollout_reference.py check /tmp/rollouts.pt     # on the code after it

``write`` builds every distinct row of ``configs/ablation/*.yaml`` (plus a few variants the tables do
not reach) at the smoke profile, perturbs every parameter with seeded noise (so no path sits at an
initial value that hides a change), rolls 4 windows of the smoke test split for 12 frames with two frames
missing in half the batch, and stores overrides, weights, outputs and the parameters' gradients of a fixed
random weighting of the outputs (the backward pass through the loop). ``check`` rebuilds each row from the
stored overrides (renamed through :data:`KEY_RENAMES` where a key has moved), loads the stored weights
(parameter names through :data:`PARAM_RENAMES`) and prints the largest relative difference per row; it
exits 1 if any exceeds ``--tol`` (1e-6).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import torch
import yaml

#: override keys that moved: old prefix -> new prefix (regular expressions on the key, left of '=')
KEY_RENAMES: dict[str, str] = {
    # issue 27: PDDynamics built from one section per part; the loop's own choices in the model group
    r"^dynamics\.(joint_control|torque_scaling|force_clamp)$": r"dynamics.control.\1",
    r"^dynamics\.(kp_ceiling|kd_ceiling)$": r"dynamics.gains.\1",
    r"^dynamics\.gain_temperature$": "dynamics.gains.temperature",
    r"^dynamics\.learn_ceilings$": "dynamics.gains.learnable",
    r"^dynamics\.contact_jacobian$": "dynamics.contacts.jacobian",
    r"^dynamics\.grf_compensation$": "dynamics.contacts.grf_compensation",
    r"^dynamics\.(substeps|substep_error|quat_mode|velocity_limit)$": r"dynamics.integration.\1",
    r"^dynamics\.(mass_regularization|bias_velocity_scale)$": r"dynamics.priors.\1",
    r"^dynamics\.prior_threads$": "dynamics.priors.threads",
    r"^dynamics\.reset_mode$": "model.reset.rule",
    r"^dynamics\.rotation_reset$": "model.reset.threshold",
    r"^filter\.(innovation|gain_input)$": r"model.\1",
}
#: parameter / buffer names that moved: old name pattern -> new (regular expressions)
PARAM_RENAMES: dict[str, str] = {
    r"^dynamics\.(log_kp_ceiling|log_kd_ceiling)$": r"dynamics.gains.\1",
    r"^dynamics\.grf_compensation$": "dynamics.contacts.grf_compensation",
}

EXTRA_ROWS = [
    ["filter=kalmannet", "dynamics=pd_inertia_bias", "model.feed_mass_matrix=true"],
    ["filter=kalmannet", "dynamics=pd", "model.feed_mass_matrix=true", "model.state_input=compact"],
    ["filter=none", "dynamics=pd", "dynamics.substep_error=fixed", "dynamics.reset_mode=ours"],
    ["filter=kalmannet", "dynamics=pd_inertia_bias", "dynamics.contact_jacobian=pinocchio"],
    ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias", "dynamics.joint_control=torque"],
    ["filter=classical_kf", "filter.ratio=1", "dynamics=pd", "dynamics.joint_control=torque",
     "dynamics.torque_scaling=total_mass", "dynamics.quat_mode=exp"],
    ["filter=gaussian", "dynamics=pd_inertia_bias"],
    ["filter=one_euro", "dynamics=pd_inertia_bias"],
]
FRAMES = 12


def rows() -> list[list[str]]:
    """Every distinct override list of the ablation YAMLs, then :data:`EXTRA_ROWS`."""
    root = Path(__file__).resolve().parents[1] / "configs" / "ablation"
    seen, out = set(), []
    for path in sorted(root.glob("*.yaml")):
        for row in yaml.safe_load(path.read_text())["rows"]:
            # (the data's and the observation's keys change the inputs, not the loop; the smoke data has its own)
            ov = [o for o in row["overrides"] if not o.startswith(("observation.", "dataset.", "trainer."))]
            if tuple(ov) not in seen:
                seen.add(tuple(ov))
                out.append(ov)
    for ov in ([rename_override(o) for o in row] for row in EXTRA_ROWS):  # (written with keys since moved)
        if tuple(ov) not in seen:
            seen.add(tuple(ov))
            out.append(ov)
    return out


def rename_key(key: str) -> str:
    for old, new in KEY_RENAMES.items():
        key = re.sub(old, new, key)
    return key


def rename_override(ov: str) -> str:
    key, _, value = ov.partition("=")
    return f"{rename_key(key)}={value}"


def rename_params(sd: dict) -> dict:
    out = {}
    for name, v in sd.items():
        for old, new in PARAM_RENAMES.items():
            name = re.sub(old, new, name)
        out[name] = v
    return out


def _inputs(cache: str) -> tuple[torch.Tensor, torch.Tensor]:
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose

    dm = MotionDataModule(compose(["profile=smoke", f"cache_dir={cache}"]))
    dm.setup()
    obs = dm.test_set.tensors["observation"][:4, :FRAMES].clone()
    valid = torch.ones(obs.shape[:2], dtype=obs.dtype)
    valid[::2, 5] = 0.0
    valid[::2, 8] = 0.0
    return obs, valid


def _system(overrides: list[str], cache: str):
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    return OSDSystem.from_config(compose(["profile=smoke", f"cache_dir={cache}", *overrides])).eval()


def _rollout(system, obs, valid) -> dict[str, torch.Tensor]:
    with torch.no_grad():
        return {k: v.detach().clone() for k, v in system.rollout(obs.to(torch.float32), valid).items()}


def _gradients(system, obs, valid) -> dict[str, torch.Tensor]:
    """Every trainable parameter's gradient of a fixed random weighting of the rollout's outputs (seeded per
    output key and shape): the backward pass through the whole loop, which the training step runs."""
    system.zero_grad(set_to_none=True)
    out = system.rollout(obs.to(torch.float32), valid)
    total = 0.0
    for k in sorted(out):
        gen = torch.Generator().manual_seed(sum(map(ord, k)))
        if out[k].requires_grad:
            total = total + (out[k] * torch.randn(out[k].shape, generator=gen, dtype=out[k].dtype)).sum()
    if not torch.is_tensor(total):
        return {}
    total.backward()
    return {n: p.grad.detach().clone() for n, p in system.named_parameters() if p.grad is not None}


def write(path: str, cache: str) -> None:
    obs, valid = _inputs(cache)
    store = {"obs": obs, "valid": valid, "rows": []}
    for i, ov in enumerate(rows()):
        torch.manual_seed(1000 + i)
        system = _system(ov, cache)
        with torch.no_grad():
            for p in system.parameters():
                p.add_(0.01 * torch.randn_like(p))
        store["rows"].append({"overrides": ov, "state_dict": {k: v.clone() for k, v in system.state_dict().items()},
                              "out": _rollout(system, obs, valid), "grads": _gradients(system, obs, valid)})
        print(f"{i:3d} {' '.join(ov)}")
    torch.save(store, path)
    print(f"wrote {len(store['rows'])} rows to {path}")


def check(path: str, cache: str, tol: float) -> int:
    store = torch.load(path, weights_only=True)  # tensors, lists, dicts and strings only
    worst_all = 0.0
    bad = 0
    for i, row in enumerate(store["rows"]):
        # (QuaMo's own keys, e.g. dynamics.kp_ceiling, are not the PD dynamics' moved ones)
        quamo = "dynamics=quamo" in row["overrides"]
        ov = row["overrides"] if quamo else [rename_override(o) for o in row["overrides"]]
        system = _system(ov, cache)
        system.load_state_dict(rename_params(row["state_dict"]), strict=True)
        out = _rollout(system, store["obs"], store["valid"])
        worst = 0.0
        if set(out) != set(row["out"]):
            print(f"{i:3d} outputs differ: {sorted(out)} vs {sorted(row['out'])}")
            bad += 1
            continue
        compared = [(out[k], ref) for k, ref in row["out"].items()]
        if "grads" in row:  # references written before gradients were stored compare the outputs only
            grads = _gradients(system, store["obs"], store["valid"])
            if set(grads) != set(rename_params(row["grads"])):
                print(f"{i:3d} gradients differ in which parameters have one")
                bad += 1
                continue
            compared += [(grads[n], g) for n, g in rename_params(row["grads"]).items()]
        for new, ref in compared:
            scale = ref.abs().max().clamp_min(1e-12)
            worst = max(worst, float((new - ref).abs().max() / scale))
        worst_all = max(worst_all, worst)
        flag = "" if worst <= tol else "  <-- DIFFERS"
        bad += worst > tol
        print(f"{i:3d} max rel diff {worst:.2e}  {' '.join(ov)}{flag}")
    print(f"{len(store['rows'])} rows, largest relative difference {worst_all:.2e}, {bad} above {tol:g}")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("write", "check"))
    ap.add_argument("path")
    ap.add_argument("--cache", default="/tmp/osdbench_rollout_cache")
    ap.add_argument("--tol", type=float, default=1e-6)
    a = ap.parse_args(argv)
    if a.mode == "write":
        write(a.path, a.cache)
        return 0
    return check(a.path, a.cache, a.tol)


if __name__ == "__main__":
    sys.exit(main())
