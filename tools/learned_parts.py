"""What each learned part of a trained fusing row is worth: the row scored as trained and with one part
switched off at evaluation (issue 28: why the loop that tracks on its own, ``dynamics=pd_mass_scaled``,
makes OSDCap and cKF 1/1 worse than the authors' loop that does not).

    python tools/learned_parts.py runs/physics-default/{cKF_1_1,OSDCap}/seed*          # any trained run folders
    python tools/learned_parts.py --out reports/learned_parts_cmu runs/physics-default/*/seed*

Each run is rolled over the windows its own config evaluates (``dataset.evaluate_on``, ``dataset.eval_draws``;
the physics table's are the validation subjects, never the test split) and scored (MPJPE, GRP) six ways:

* ``as trained``;
* ``C, H = I``: the learned observation and adaptation matrices of the innovation C q_hat - H q_{t+1|t} put
  back to the identity (what they learned of the observation's systematic error);
* ``no Jacobian head``: the contact Jacobians' rows that OSDNet's head predicts (root rotation and joints,
  ``dynamics.contacts.jacobian`` authors / com) set to zero, the fixed root-translation part kept: the feet's
  forces then act on the root's translation only (``authors``) or through the centre of mass (``com``);
* ``no inertia bias``: M^b = 0 in (M^-1 + M^b) (eq. 9);
* ``no contact force``: lambda = 0 (eq. 8);
* ``prediction held``: the simulated velocity set to zero, so q_{t+1|t} = q_{t|t} (the fusion then weighs the
  observation against the last output, with the row's own gain): what the physics' prediction adds to it;
* ``gain held constant`` (learned gains only): K (67 x 67) replaced at every step by its mean over the ``as
  trained`` rollout of the same windows: what the gain's dependence on the input adds to a constant gain.

It also records two sizes along the ``as trained`` rollout: ``‖Mᵇ M‖``, the inertia bias's change of the
response to a generalized force, ||M^b M||_F / ||I||_F (0: none; under the authors' law M^b also multiplies the
PD force, so this is how far it reshapes the PD's gains into a coupled matrix), ``‖λ‖ joints``, the
contact force's joint part (N m, or per unit mass under the authors' law, as the law applies it), and, for a
learned gain, ``K spread``: the std of each diagonal entry of K over the frames and windows, averaged over the 67
entries (0: a constant gain), beside ``K diag``, the diagonal's mean.

An intervention at evaluation, not a retraining: it says what the trained row relies on.

``--initial LABEL=OVERRIDE,OVERRIDE ...``: also, for untrained rows of those configs, the norm of the training
loss's gradient into each of OSDNet's heads at initialisation (the first ``--batches`` training batches of the
row's own data, the same seed per row): where the first steps of training put their weight.

Writes ``<out>.csv`` and ``<out>.md`` (and ``<out>_initial.csv``); names the CPU. Every figure is from this run
of this code.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

METRICS = ("mpjpe", "grp")
INTERVENTIONS = ("as trained", "C, H = I", "no Jacobian head", "no inertia bias", "no contact force",
                 "prediction held", "gain held constant")


def _record_gain(system, gains: dict) -> None:
    """Wrap a learned gain so that each step's K (B, 67, 67) is summed into ``gains`` (the mean a constant
    gain is held at) and its diagonal kept (its spread over frames)."""
    gain = system.filter.gain

    def recorded(*args, **kw):
        k, h = gain(*args, **kw)
        gains["sum"] = gains.get("sum", 0.0) + k.detach().sum(0)
        gains["n"] = gains.get("n", 0) + k.shape[0]
        gains.setdefault("diag", []).append(torch.diagonal(k.detach(), dim1=-2, dim2=-1))
        return k, h
    system.filter.gain = recorded


def _intervene(system, name: str, sizes: dict | None = None, gains: dict | None = None):
    """Patch the loaded ``system`` (instance attributes shadowing its parts' methods) for intervention
    ``name``; with ``sizes``, collect the inertia bias's and the contact force's sizes per step; ``gains``: the
    learned gain's record of the ``as trained`` pass (:func:`_record_gain`), read by ``gain held constant``."""
    dyn = system.dynamics
    learned_gain = system.filter.name == "kalmannet"
    if name == "as trained" and learned_gain and gains is not None:
        _record_gain(system, gains)
    if name == "gain held constant":
        if not learned_gain or not gains:
            return False
        gain, mean = system.filter.gain, gains["sum"] / gains["n"]

        def held(*args, **kw):
            k, h = gain(*args, **kw)
            return mean.to(k).expand_as(k), h
        system.filter.gain = held
        return True
    if name == "C, H = I":
        if getattr(system, "C", None) is None:
            return False
        with torch.no_grad():
            system.C.copy_(torch.eye(system.C.shape[0]))
            system.H.copy_(torch.eye(system.H.shape[0]))
        return True
    if name == "no Jacobian head":
        jacobians = dyn.contacts.jacobians

        def without_head(character, q, predicted, m=None):
            fixed = predicted.clone()
            fixed[:, :, 3:] = 0.0  # rows 0..2 are replaced by the fixed part (authors / com) anyway
            return jacobians(character, q, fixed, m)
        dyn.contacts.jacobians = without_head
        return dyn.contacts.jacobian in ("authors", "com")
    update = dyn.velocity_update

    def patched(q_start, q_target, qd, kp, kd, m, h, lam, m_bias, dt, **kw):
        if sizes is not None:
            if m_bias is not None:
                mbm = torch.linalg.matrix_norm(m_bias.to(m) @ m) / m.shape[-1] ** 0.5
                sizes.setdefault("‖Mᵇ M‖", []).append(float(mbm.mean()))
            sizes.setdefault("‖λ‖ joints", []).append(float(lam[:, 6:].norm(dim=-1).mean()))
        if name == "no inertia bias":
            m_bias = None
        if name == "no contact force":
            lam = torch.zeros_like(lam)
        qd_new, qdd, q_end = update(q_start, q_target, qd, kp, kd, m, h, lam, m_bias, dt, **kw)
        if name == "prediction held":
            qd_new = torch.zeros_like(qd_new)
        return qd_new, qdd, q_end
    dyn.velocity_update = patched
    return name != "no inertia bias" or dyn.inertia_bias


def score_run(run: Path) -> list[dict]:
    """One run folder: a record per intervention (MPJPE, GRP means over its evaluation windows)."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.training.evaluate import evaluate
    from osdbench.training.runner import load_system, run_config

    dm = MotionDataModule(run_config(run))
    dm.setup()
    first = load_system(run)
    if not first.filter.fuses:
        raise SystemExit(f"{run}: filter={first.filter.name} does not fuse a prediction; this tool scores fusing "
                         "rows (OSDCap, cKF)")
    records, gains = [], {}
    for name in INTERVENTIONS:  # each intervention patches its own fresh copy of the trained system
        system = first if name == INTERVENTIONS[0] else load_system(run)
        sizes = {} if name == "as trained" else None
        if not _intervene(system, name, sizes, gains):
            continue  # the row has no such part
        df, _ = evaluate(system, dm.test_set, metrics=METRICS)
        rec = {"row": run.parent.name, "seed": run.name, "intervention": name,
               **{m: float(df[m].mean()) for m in METRICS}}
        for key, vals in (sizes or {}).items():
            rec[key] = float(np.mean(vals))
        if name == "as trained" and gains:
            diag = torch.cat(gains["diag"])  # (steps x windows, 67)
            rec["K diag"], rec["K spread"] = float(diag.mean()), float(diag.std(0).mean())
        records.append(rec)
        print(f"{run}: {name:18s} " + " ".join(f"{m} {rec[m]:.1f}" for m in METRICS), flush=True)
    return records


def initial_gradients(label: str, overrides: list[str], batches: int) -> dict:
    """Gradient norms of the training loss into each OSDNet head (trunk, pd_head, inertia_head, contact_head,
    force_head, jacobian_head) of an untrained row of ``overrides``, each the root of the summed squares over
    its parameters, averaged over the first ``batches`` training batches (unshuffled, ``trainer.batch_size``)."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose
    from osdbench.training.lightning_module import OSDModule

    cfg = compose(overrides)
    dm = MotionDataModule(cfg)
    dm.setup()
    tens, size = dm.train_set.tensors, int(cfg.trainer.batch_size)
    torch.manual_seed(int(cfg.seed))
    module = OSDModule(cfg).train()
    norms: dict[str, list[float]] = {}
    for i in range(batches):
        batch = {k: v[i * size:(i + 1) * size] for k, v in tens.items() if torch.is_tensor(v)}
        module.zero_grad()
        loss = module._loss(batch)
        (loss[0] if isinstance(loss, tuple) else loss).backward()
        per_head: dict[str, float] = {}
        for name, p in module.system.net.named_parameters():
            if p.grad is not None:
                head = name.split(".")[0]
                per_head[head] = per_head.get(head, 0.0) + float(p.grad.pow(2).sum())
        for head, sq in per_head.items():
            norms.setdefault(head, []).append(sq ** 0.5)
    print(f"{label}: " + ", ".join(f"{h} {np.mean(v):.3g}" for h, v in norms.items()), flush=True)
    return {"row": label, "batches": batches, **{h: float(np.mean(v)) for h, v in norms.items()}}


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per row and intervention: mean ± std over seeds of MPJPE and GRP, and MPJPE's change from as trained."""
    base = df[df.intervention == "as trained"].set_index(["row", "seed"])["mpjpe"]
    df = df.assign(delta=df.mpjpe - base.reindex(pd.MultiIndex.from_frame(df[["row", "seed"]])).to_numpy())
    out = []
    for (row, name), g in df.groupby(["row", "intervention"], sort=False):
        fmt = lambda c: f"{g[c].mean():.1f} ± {g[c].std(ddof=0):.1f}"  # noqa: E731
        rec = {"row": row, "intervention": name, "MPJPE": fmt("mpjpe"), "change": f"{g['delta'].mean():+.1f}",
               "GRP": fmt("grp"), "seeds": len(g)}
        for key in ("‖Mᵇ M‖", "‖λ‖ joints", "K diag", "K spread"):
            if key in g and g[key].notna().any():
                rec[key] = f"{g[key].mean():.3g}"
        out.append(rec)
    return pd.DataFrame(out).fillna("")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help="trained run folders (runs/<table>-<profile>/<row>/seed<k>)")
    ap.add_argument("--out", default="reports/learned_parts", help="writes <out>.csv and <out>.md")
    ap.add_argument("--initial", nargs="*", default=[], metavar="LABEL=OVERRIDES",
                    help="untrained rows (comma-separated overrides): the loss's gradient norm into each head")
    ap.add_argument("--batches", type=int, default=4, help="training batches for --initial")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    from osdbench.jobs.bench.timing import machine
    from osdbench.plumbing.outputs import markdown_table
    from osdbench.training.runner import code_version

    if not a.runs and not a.initial:
        ap.error("name trained run folders, or untrained rows with --initial")
    t0 = time.time()
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sections = []
    if a.runs:
        df = pd.DataFrame([r for run in a.runs for r in score_run(Path(run))])
        df.to_csv(out.with_suffix(".csv"), index=False)
        sections.append("Each run scored on the windows its own config evaluates, as trained and with one part "
                        "switched off at evaluation (`tools/learned_parts.py` says what each intervention does). "
                        "MPJPE and GRP in mm, mean ± std over seeds; `change`: MPJPE minus as trained.\n\n"
                        + markdown_table(summarize(df)) + "\n")
    if a.initial:
        grads = pd.DataFrame([initial_gradients(spec.split("=", 1)[0], spec.split("=", 1)[1].split(","), a.batches)
                              for spec in a.initial])
        grads.to_csv(out.parent / f"{out.name}_initial.csv", index=False)
        sections.append("## At initialisation: where the loss's gradient goes\n\nThe norm of the training loss's "
                        f"gradient into each of OSDNet's heads, untrained, mean over the first {a.batches} training "
                        "batches of each row's data (`--initial`).\n\n" + markdown_table(grads.round(3)) + "\n")
    command = shlex.join(["python", "tools/learned_parts.py", *(argv if argv is not None else sys.argv[1:])])
    cpu = machine("cpu")["cpu"]
    title = ("What each learned part of a fusing row is worth" if a.runs
             else "Where training starts: the heads' gradients")
    text = (f"# {title} (measured)\n\n`{command}` at code "
            f"`{code_version()}`, {time.time() - t0:.0f} s, 1 torch thread ({cpu}).\n\n" + "\n".join(sections))
    out.with_suffix(".md").write_text(text)
    print(f"wrote {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
