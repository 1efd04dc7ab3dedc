"""Why does the physics not carry the motion? Instrumented rollouts of PD-only and OSDCap, untrained and after
a few epochs, on the default data's test windows (issue 28, item 1).

    python tools/physics_diagnosis.py                       # PD-only and OSDCap at 0, 1 and 4 epochs
    python tools/physics_diagnosis.py --epochs 0,1,4,15 --out reports/physics_diagnosis

For every (row, epochs) it trains the row with ``trainer.max_epochs=<epochs>`` (the default profile otherwise;
0 = the untrained loop) and rolls it over the test windows with the dynamics' parts wrapped (nothing in the
package changes), recording per step:

* the root's height error z - z_gt and horizontal error |xy - xy_gt| against the ground truth over time;
* the share of generalized-force entries at their clamp, per group (root translation / rotation / joints);
* the network's vertical contact force over body weight, during ground-truth contact and outside it;
* the PD tracking error |err| per group at the start of each frame (what the PD acts on);
* how close the gains sit to their ceilings (kp / ceiling, per group).

Writes ``<out>.md``, ``<out>.csv`` and ``<out>_root.png``. Every figure is from this run of this code.

``--trained "PD (only)=RUN,OSDCap=RUN" --overrides dataset=cmu,dataset.evaluate_on=val`` asks of trained
weights (a run directory, or a Lightning checkpoint of the row built with the overrides) what holds the body
up: the root's vertical acceleration split into the physical part (M + eps I)^-1 F and the learned inertia
bias's part M^b F (eq. 9), and the same rollout with M^b removed. Writes ``<out>_support.md`` / ``.csv``.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

ROWS = {
    "TRACE (observation)": ["filter=none", "dynamics=none"],
    "PD (only)": ["filter=none", "dynamics=pd_inertia_bias"],
    "OSDCap": ["filter=kalmannet", "dynamics=pd_inertia_bias"],
}
GROUPS = {"translation": slice(0, 3), "rotation": slice(3, 6), "joints": slice(6, 66)}


def _zero_h(joints_only: bool):
    def patch(step):
        def wrapped(self, host):
            m, h, com, m_inv = step(self, host)
            h = h.clone()
            h[:, 6 if joints_only else 0:] = 0.0
            return m, h, com, m_inv
        return wrapped
    return patch


def _minv_without_root_joint_coupling(step):
    def wrapped(self, host):
        m, h, com, m_inv = step(self, host)
        m_inv = m_inv.clone()
        m_inv[:, :6, 6:] = 0.0
        m_inv[:, 6:, :6] = 0.0
        return m, h, com, m_inv
    return wrapped


PRESCRIBED = ["dynamics.control.joint_control=prescribed", "dynamics.gains.kp_ceiling=[900,900,900]",
              "dynamics.gains.kd_ceiling=[60,60,60]"]
#: untrained PD-only variants (``--variants``): (overrides, a patch of RigidBodyPriors.step or None), each
#: removing one suspect; what changes MPJPE says what keeps the untrained loop from tracking
VARIANTS = {
    "as configured (authors' law)": ([], None),
    "kd ceilings x10": (["dynamics.gains.kd_ceiling=[15,1,0.5]"], None),
    "kp ceilings x4": (["dynamics.gains.kp_ceiling=[100,48,6.4]"], None),
    "joint kp 16, kd 1 (at the clamp)": (["dynamics.gains.kp_ceiling=[25,12,16]",
                                          "dynamics.gains.kd_ceiling=[1.5,0.1,1]"], None),
    "joint kp 16, kd 1, joint clamp 1e4": (["dynamics.gains.kp_ceiling=[25,12,16]",
                                            "dynamics.gains.kd_ceiling=[1.5,0.1,1]",
                                            "dynamics.control.force_clamp=[1500,500,10000]"], None),
    "h = 0 (no gravity, Coriolis)": ([], _zero_h(False)),
    "h = 0 on the joints only": ([], _zero_h(True)),
    "M^-1 without root-joint coupling": ([], _minv_without_root_joint_coupling),
    "no inertia-bias head (pd)": (["dynamics=pd"], None),
    "Pinocchio foot Jacobians": (["dynamics.contacts.jacobian=pinocchio"], None),
    "Jacobian head from the rest pose (predicted)": (["dynamics.contacts.jacobian=predicted"], None),
    "sub-step error fixed": (["dynamics.integration.substep_error=fixed"], None),
    "prescribed law, kp 900, kd 60": (PRESCRIBED, None),
    "support at the centre of mass (com)": (["dynamics.contacts.jacobian=com"], None),
    "support at the centre of mass, kp x4, kd x2": (["dynamics.contacts.jacobian=com",
                                                    "dynamics.gains.kp_ceiling=[100,48,6.4]",
                                                    "dynamics.gains.kd_ceiling=[3,0.2,0.1]"], None),
    # the PD force M(q) a (every mode at omega^2 = kp) and the COM support: configs/dynamics/pd_mass_scaled.yaml
    "M-scaled PD (M a), com, kp 900, kd 60": (["dynamics=pd_mass_scaled"], None),
}
#: variants also rolled with the ground truth as their observation (a clean target: does the loop follow it?)
CLEAN_TARGET = ("as configured (authors' law)", "support at the centre of mass (com)",
                "M-scaled PD (M a), com, kp 900, kd 60")


class Probe:
    """Wraps a system's dynamics parts (instance attributes shadowing the methods) and collects per-step values."""

    def __init__(self, system):
        self.system = system
        self.records: dict[str, list] = {"clamp": [], "lam": [], "err": [], "kp_ratio": [], "omega_h": [], "zeta": [],
                                         "modes": []}
        dyn = system.dynamics
        law, contacts, gains = dyn.law, dyn.contacts, dyn.gains
        clamp, force, gain_fwd, vel = law.clamp, contacts.force, gains.forward, dyn.velocity_update
        limit = law.force_limit

        def clamp_probe(f, part=slice(None)):
            if part == slice(None):
                lim = limit.to(f)
                at = (f.abs() >= lim * (1 - 1e-6)).float()
                self.records["clamp"].append({g: float(at[:, s].mean()) for g, s in GROUPS.items()})
            return clamp(f, part)

        def force_probe(jac, rho, f):
            lam = force(jac, rho, f)
            self.records["lam"].append(lam.detach()[:, 2].clone())
            return lam

        def gains_probe(raw):
            kp, kd = gain_fwd(raw)
            ceil = torch.cat([gains.log_kp_ceiling]).exp().detach()
            self.records["kp_ratio"].append({g: float((kp[:, s] / ceil[i]).mean()) for i, (g, s) in
                                             enumerate(GROUPS.items())})
            return kp, kd

        def vel_probe(q_start, q_target, *a, **k):
            from osdbench.core import state
            from osdbench.simulators.force_laws import AuthorsLaw

            err = state.difference(q_target, q_start).detach().abs()
            self.records["err"].append({g: float(err[:, s].mean()) for g, s in GROUPS.items()})
            kp, kd, dt = a[1], a[2], a[7]  # (qd, kp, kd, m, h, lam, m_bias, dt)
            m_inv = k.get("m_inv")
            if isinstance(law, AuthorsLaw) and m_inv is not None:
                # each dof as a damped oscillator: stiffness m_total kp, damping m_total kd, inertia 1 / (M^-1)_ii
                inv = torch.diagonal(m_inv, dim1=-2, dim2=-1).detach()
                omega = (dyn.total_mass * kp.detach() * inv).clamp_min(0).sqrt()
                zeta = dyn.total_mass * kd.detach() * inv / (2 * omega.clamp_min(1e-9))
                h = dt / dyn.integrator.substeps
                self.records["omega_h"].append({g: (float((omega[:, s] * h).median()),
                                                    float(((omega[:, s] * h) > 2).float().mean()))
                                                for g, s in GROUPS.items()})
                self.records["zeta"].append({g: float(zeta[:, s].median()) for g, s in GROUPS.items()})
                # the coupled loop's modes: eigenvalues of (M^-1 + M^b) m_total diag(kp), as omega^2
                eig = torch.linalg.eigvals(m_inv.detach().double() * (dyn.total_mass * kp.detach().double()
                                                                      ).unsqueeze(-2)).real.clamp_min(0)
                w = eig.sqrt()
                self.records["modes"].append((float((w.amax(-1) * h).mean()), float(w.amin(-1).mean())))
            return vel(q_start, q_target, *a, **k)

        law.clamp, contacts.force, gains.forward, dyn.velocity_update = clamp_probe, force_probe, gains_probe, vel_probe


class SupportProbe:
    """What accelerates the root vertically, per sub-step (the authors' force law): the physical part
    (M + eps I)^-1 F and the inertia bias's part M^b F of qdd_z, F the law's clamped force (read from its
    ``clamp``). ``without_bias``: the law applies (M + eps I)^-1 alone (M^b removed from the rollout)."""

    def __init__(self, system, without_bias: bool = False):
        from osdbench.simulators.force_laws import AuthorsLaw, matvec

        law = system.dynamics.law
        if not isinstance(law, AuthorsLaw):
            raise SystemExit("--trained reads the authors' force law (dynamics.control.joint_control=authors)")
        self.records: list[torch.Tensor] = []
        inverse, clamp, acceleration, parts = law.inverse_inertia, law.clamp, law.acceleration, {}

        def inverse_probe(m, m_bias, m_inv=None):
            plain = inverse(m, None, m_inv)
            parts["plain"], parts["bias"] = plain, None if without_bias else m_bias
            return plain if parts["bias"] is None else plain + m_bias

        def clamp_probe(f, part=slice(None)):
            parts["force"] = clamp(f, part)
            return parts["force"]

        def acceleration_probe(*args, **kwargs):
            qdd = acceleration(*args, **kwargs)
            f = parts["force"]
            physical = matvec(parts["plain"], f)[:, 2]
            bias = torch.zeros_like(physical) if parts["bias"] is None else matvec(parts["bias"], f)[:, 2]
            self.records.append(torch.stack([physical, bias, f[:, 2]], -1).detach())
            return qdd

        law.inverse_inertia, law.clamp, law.acceleration = inverse_probe, clamp_probe, acceleration_probe


def _checkpoint_system(row: str, checkpoint: str, data: list[str]):
    """A run directory's trained system (its own config), or the row's system (``data`` overrides) with the
    weights of a Lightning checkpoint file (``state_dict`` keys ``system.*``)."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose
    from osdbench.training.runner import load_system, read_checkpoint

    if Path(checkpoint).is_dir():
        return load_system(checkpoint)
    key = next((k for k in ROWS if row.startswith(k)), None)  # "PD (only), 800 steps" -> the PD (only) row
    if key is None:
        raise SystemExit(f"--trained {row}={checkpoint}: a checkpoint file's label starts with a row: {list(ROWS)}")
    system = OSDSystem.from_config(compose([*data, *ROWS[key]]))
    state = read_checkpoint(Path(checkpoint))
    system.load_state_dict({k.removeprefix("system."): v for k, v in state.items() if k.startswith("system.")})
    return system.eval()


def support(system, tens, n_windows: int, without_bias: bool) -> dict:
    """Rollout with :class:`SupportProbe`: MPJPE, the root height error at the window's end, the vertical
    contact force over body weight and the root's vertical acceleration by part (m/s^2, means)."""
    from osdbench.core import metrics

    probe = SupportProbe(system, without_bias)
    lam_probe = Probe(system)
    subject = tens["bone_log_scale"][:n_windows] if "bone_log_scale" in tens else None  # the scored bones
    with torch.no_grad():
        out = system.rollout(tens["observation"][:n_windows], None, subject)
        pred = system.keypoints(out["q"].float(), subject)
    rec = torch.cat(probe.records)
    lam = torch.stack(lam_probe.records["lam"], 1).numpy()
    in_contact = tens["contacts"][:n_windows, 1:].numpy().max(-1) > 0.5
    dz = out["q"][:, -1, 2] - tens["q"][:n_windows, -1, 2].to(out["q"])
    return {"mpjpe_mm": float(metrics.mpjpe(pred[:, 1:], tens["keypoints"][:n_windows, 1:]).mean()),
            "height_err_mm@end": float(dz.mean() * 1000),
            "vertical_force/weight in contact": float((lam / 9.81)[in_contact].mean()),
            "root qdd_z physical (M^-1 F)": float(rec[:, 0].mean()),
            "root qdd_z inertia bias (M^b F)": float(rec[:, 1].mean()),
            "root F_z / (m g)": float(rec[:, 2].mean() / (9.81 * system.dynamics.total_mass))}


def _trained_support(specs: str, data: list[str], tens, n_windows: int) -> pd.DataFrame:
    rows = []
    for spec in specs.split(","):
        row, checkpoint = spec.split("=", 1)
        for without_bias in (False, True):
            summary = support(_checkpoint_system(row, checkpoint, data), tens, n_windows, without_bias)
            rows.append({"row": row, "M^b": "removed" if without_bias else "as trained", **summary})
            print(f"{row}, M^b {rows[-1]['M^b']}: MPJPE {summary['mpjpe_mm']:.1f} mm", flush=True)
    return pd.DataFrame(rows)


def _system(row: str, overrides: list[str], epochs: int, runs: Path):
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose
    from osdbench.training.runner import load_system, run, run_dir

    if epochs == 0:
        torch.manual_seed(0)
        return OSDSystem.from_config(compose(overrides)).eval(), 0.0
    slug = "".join(ch for ch in row.lower() if ch.isalnum())
    cfg = compose([*overrides, f"trainer.max_epochs={epochs}", f"runs_dir={runs}", f"name={slug}_{epochs}ep"])
    t0 = time.time()
    run(cfg, progress=False, print_table=False)
    return load_system(run_dir(cfg)), time.time() - t0


def diagnose(system, tens, n_windows: int) -> tuple[dict, dict]:
    """Instrumented rollout over the first ``n_windows`` test windows: (summary, per-frame curves)."""
    from osdbench.core import metrics

    simulates = system.dynamics.simulates
    probe = Probe(system) if simulates else None
    obs = tens["observation"][:n_windows]
    valid = tens["valid"][:n_windows] if "valid" in tens else None
    subject = tens["bone_log_scale"][:n_windows] if "bone_log_scale" in tens else None  # the scored bones
    with torch.no_grad():
        out = system.rollout(obs, valid, subject)
        pred = system.keypoints(out["q"].float(), subject)
    q, q_gt = out["q"].numpy(), tens["q"][:n_windows].numpy()
    contacts = tens["contacts"][:n_windows].numpy()  # (B, T, 2)
    dz = q[..., 2] - q_gt[..., 2]  # root height error (B, T), m
    dxy = np.linalg.norm(q[..., :2] - q_gt[..., :2], axis=-1)
    from osdbench.core import state

    q_t, q_gt_t = out["q"], tens["q"][:n_windows].to(out["q"])
    rot_err = state.quat_log(state.quat_mul(state.root_quat(q_t), state.quat_conjugate(state.root_quat(q_gt_t))))
    rot_err = rot_err.norm(dim=-1).numpy()  # (B, T) angle of the root rotation's error, rad
    gt_kp = tens["keypoints"][:n_windows]
    per_frame = metrics.joint_errors(pred, gt_kp, "root").mean(-1).numpy() * 1000  # (B, T) root-relative mm
    mpjpe = float(metrics.mpjpe(pred[:, 1:], gt_kp[:, 1:]).mean())
    t_end = dz.shape[1] - 1
    summary = {
        "mpjpe_mm": mpjpe,
        **{f"mpjpe_mm@{t}": float(per_frame[:, t].mean()) for t in (1, 5, 10, t_end)},
        **{f"height_err_mm@{t}": float(dz[:, t].mean() * 1000) for t in (1, 5, 10, t_end)},
        **{f"horizontal_err_mm@{t}": float(dxy[:, t].mean() * 1000) for t in (1, 5, 10, t_end)},
        **{f"root_rotation_err_rad@{t}": float(rot_err[:, t].mean()) for t in (1, 5, 10, t_end)},
        "windows_end_20cm_low_%": float((dz[:, -1] < -0.2).mean() * 100),
    }
    curves = {"height_err_mm": dz.mean(0) * 1000, "horizontal_err_mm": dxy.mean(0) * 1000,
              "mpjpe_mm": per_frame.mean(0)}
    if not simulates:
        return summary, curves
    lam = torch.stack(probe.records["lam"], 1).numpy()  # (B, T - 1) vertical generalized contact force
    dyn = system.dynamics
    weight = 9.81 if dyn.force_per_unit_mass else 9.81 * dyn.total_mass
    ratio = lam / weight
    in_contact = contacts[:, 1:].max(-1) > 0.5
    mean = lambda recs, g: float(np.mean([r[g] for r in recs]))  # noqa: E731
    summary.update({
        **{f"at_clamp_%/{g}": 100 * mean(probe.records["clamp"], g) for g in GROUPS},
        "vertical_force/weight in contact": float(ratio[in_contact].mean()) if in_contact.any() else float("nan"),
        "vertical_force/weight no contact": float(ratio[~in_contact].mean()) if (~in_contact).any() else float("nan"),
        **{f"pd_err/{g}": mean(probe.records["err"], g) for g in GROUPS},
        **{f"kp/ceiling/{g}": mean(probe.records["kp_ratio"], g) for g in GROUPS},
    })
    if probe.records["omega_h"]:
        summary.update({f"omega*h median/{g}": float(np.mean([r[g][0] for r in probe.records["omega_h"]]))
                        for g in GROUPS})
        summary.update({f"omega*h>2 %/{g}": 100 * float(np.mean([r[g][1] for r in probe.records["omega_h"]]))
                        for g in GROUPS})
        summary.update({f"damping ratio median/{g}": mean(probe.records["zeta"], g) for g in GROUPS})
        modes = np.array(probe.records["modes"])
        summary.update({"modal omega*h max": float(modes[:, 0].mean()),
                        "modal omega min (rad/s)": float(modes[:, 1].mean())})
    return summary, curves


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", default="0,1,4")
    ap.add_argument("--rows", default=",".join(ROWS))
    ap.add_argument("--windows", type=int, default=64, help="test windows rolled (the first N)")
    ap.add_argument("--runs", default="runs/physics_diagnosis")
    ap.add_argument("--out", default="reports/physics_diagnosis")
    ap.add_argument("--variants", action="store_true", help="also the untrained PD-only variants (VARIANTS)")
    ap.add_argument("--trained", default=None,
                    help='"LABEL=RUN_DIR or ROW=CHECKPOINT,...": what holds trained weights up')
    ap.add_argument("--overrides", default="", help="comma-separated config overrides for the data and the "
                    "rows, e.g. dataset=cmu,dataset.evaluate_on=val (default: the default data's test split)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose
    from osdbench.training.runner import code_version

    data = [o for o in a.overrides.split(",") if o]
    dm = MotionDataModule(compose(data))
    dm.setup()
    tens = dm.test_set.tensors
    if a.trained:
        return _write_support(_trained_support(a.trained, data, tens, a.windows), Path(a.out), argv, a.windows)
    records, curves = [], {}
    for row in a.rows.split(","):
        for e in [int(x) for x in a.epochs.split(",")]:
            if row.startswith("TRACE") and e > 0:
                continue  # nothing to train
            system, train_s = _system(row, [*data, *ROWS[row]], e, Path(a.runs))
            summary, c = diagnose(system, tens, a.windows)
            records.append({"row": row, "epochs": e, "train_s": round(train_s, 1), **summary})
            curves[(row, e)] = c
            print(f"{row} after {e} epoch(s): MPJPE {summary['mpjpe_mm']:.1f} mm", flush=True)
    variant_rows = _variants(tens, a.windows, data) if a.variants else []
    df = pd.DataFrame(records)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out.with_suffix(".csv"), index=False)
    _plot(curves, out.parent / f"{out.name}_root.png")
    cpu = platform.processor() or platform.machine()
    command = " ".join(["python tools/physics_diagnosis.py", *(argv if argv is not None else sys.argv[1:])])
    head = (f"# Physics diagnosis (measured)\n\n`{command}` at code "
            f"`{code_version()}`, default profile, {', '.join(data) or 'the default data'}, the first {a.windows} "
            "evaluation windows, "
            f"1 torch thread ({cpu}).\n\n")
    from osdbench.plumbing.outputs import markdown_table

    wide = df.set_index(["row", "epochs"]).T
    wide.columns = [f"{r}, {e} ep" for r, e in wide.columns]
    table = markdown_table(wide.reset_index().rename(columns={"index": "figure"}))
    text = head + table + "\n"
    if variant_rows:
        vdf = pd.DataFrame(variant_rows)
        vdf.to_csv(out.parent / f"{out.name}_variants.csv", index=False)
        keep = ["variant", "mpjpe_mm", "mpjpe_mm@1", "mpjpe_mm@10", "mpjpe_mm@49", "root_rotation_err_rad@49",
                "height_err_mm@49", "at_clamp_%/joints", "damping ratio median/joints", "modal omega*h max",
                "modal omega min (rad/s)"]
        text += ("\n## Untrained PD-only, one suspect removed at a time\n\n"
                 "`modal omega*h max` / `modal omega min`: the fastest and slowest modes of the linearised loop "
                 "(eigenvalues of (M^-1 + M^b) m diag(kp), the authors' law only), omega times the sub-step h "
                 "(explicit integration needs < 2) and in rad/s. `clean target`: the ground truth as the "
                 "observation.\n\n"
                 + markdown_table(vdf[[k for k in keep if k in vdf.columns]]) + "\n")
    out.with_suffix(".md").write_text(text)
    print(f"wrote {out.with_suffix('.md')}, {out.with_suffix('.csv')}, {out.parent / (out.name + '_root.png')}")
    return 0


def _write_support(df: pd.DataFrame, out: Path, argv, n_windows: int) -> int:
    from osdbench.plumbing.outputs import markdown_table
    from osdbench.training.runner import code_version

    out.parent.mkdir(parents=True, exist_ok=True)
    path = out.parent / f"{out.name}_support"
    df.to_csv(path.with_suffix(".csv"), index=False)
    command = " ".join(["python tools/physics_diagnosis.py", *(argv if argv is not None else sys.argv[1:])])
    path.with_suffix(".md").write_text(
        f"# What holds trained weights up (measured)\n\n`{command}` at code `{code_version()}`, the first "
        f"{n_windows} evaluation windows, 1 torch thread ({platform.processor() or platform.machine()}). "
        "Root vertical acceleration in m/s^2 (means over sub-steps); F_z the net generalized force on the "
        "root's height over body weight (-1: free fall).\n\n" + markdown_table(df) + "\n")
    print(f"wrote {path.with_suffix('.md')}")
    return 0


def _variants(tens, n_windows: int, data: list[str]) -> list[dict]:
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose
    from osdbench.simulators.priors import RigidBodyPriors

    clean = {**tens, "observation": tens["q"].to(tens["observation"])}
    runs = [(name, tens) for name in VARIANTS] + [(name, clean) for name in CLEAN_TARGET]
    rows, step = [], RigidBodyPriors.step
    for name, data_tens in runs:
        overrides, patch = VARIANTS[name]
        RigidBodyPriors.step = patch(step) if patch else step
        try:
            torch.manual_seed(0)
            system = OSDSystem.from_config(compose([*data, *ROWS["PD (only)"], *overrides])).eval()
            summary, _ = diagnose(system, data_tens, n_windows)
        finally:
            RigidBodyPriors.step = step
        label = name if data_tens is tens else f"{name}, clean target"
        rows.append({"variant": label, **summary})
        print(f"variant {label}: MPJPE {summary['mpjpe_mm']:.1f} mm", flush=True)
    return rows


def _plot(curves, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for (row, e), c in curves.items():
        for ax, key in zip(axes, ("mpjpe_mm", "height_err_mm", "horizontal_err_mm")):
            ax.plot(c[key], label=f"{row}, {e} ep")
    axes[0].set(xlabel="frame", ylabel="root-relative joint error [mm]", title="MPJPE over the window")
    axes[1].set(xlabel="frame", ylabel="root z - z_gt [mm]", title="root height error (mean over windows)")
    axes[2].set(xlabel="frame", ylabel="|xy - xy_gt| [mm]", title="horizontal root error")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
