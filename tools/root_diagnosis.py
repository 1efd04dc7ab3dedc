"""Where does OSDCap's global root error come from? The root's error of the filtered state, the physics
prediction and the observation, and the gain on the root position, on training and validation windows as
a row trains (issue 28: OSDCap's GRP rises above the observation's as it trains, ``reports/learning_curve.md``).

    python tools/root_diagnosis.py                                   # OSDCap, dataset=cmu, steps 0,25,50,100,200
    python tools/root_diagnosis.py --steps 0,50 profile=smoke        # a quick look
    python tools/root_diagnosis.py --runs runs/physics-default/OSDCap/seed*   # trained runs, no training
    python tools/root_diagnosis.py --ceiling-only dataset.window=100  # only the ceiling, for other windows

One training (the default profile's recipe, a constant learning rate after the warm-up, as
``tools/learning_curve.py``); at each listed step the current weights are rolled over the first
``--windows`` training windows as trained on (``train``: their first observation draw, ``dataset.seed``),
the same windows under a fresh draw of the observation noise (``train, fresh draw``: ``dataset.seed`` + 1;
what was learned about the motion and not about the noise it was shown) and the validation windows
(``val``: ``dataset.evaluate_on=val``; never the test split), and per split it records, in mm over frames
1..T-1:

* ``grp_filtered`` / ``grp_predicted`` / ``grp_observed``: |root - root_gt| of q_{t|t}, q_{t|t-1} and the
  observation as the row reads it (with ``model.root_scale: subject``, its path rescaled by the subject's size)
  (the loss's ``t_filtered`` and ``t_predicted`` are L1 sums of the first two);
* the same split into the horizontal and the vertical part, and at the window's last frame (drift);
* ``k_root``: the mean diagonal of the gain on the root position's x, y, z (1: the observation's root,
  0: the prediction's);
* ``innovation_root``: |observation - prediction| of the root position (what the gain weighs);
* ``step_gt``: the ground truth root's step per frame, and ``velocity_carried``: the prediction's step
  q_{t|t-1} - q_{t-1|t-1} regressed on it (1: the prediction moves with the true velocity, 0: it stands);
  ``velocity_carried_first_10`` / ``velocity_carried_from_20``: the same over the window's first 10 steps and from
  step 20 on (a start from rest, or a shortfall that stays); ``joint_velocity_carried``: the same for the joint angles.

* ``path_filtered`` / ``path_observed``: the horizontal root path from the window's first frame, regressed on
  the ground truth's (1: the true path; a monocular estimator that places a subject of bone scale s at d / s
  draws a path 1 / s long; below the observation's: the row's root undershoots the motion).

``--runs RUN_DIR ...``: no training; the trained rows of those run folders (e.g. a sweep's seeds) scored the
same way on the windows their own config selects (``--by-subject``: also per CMU subject of those windows, from
the shipped asset's manifest; ``--identity-root-ch``: also with the root-position rows of the learned
observation and adaptation matrices H and C put back to the identity, an intervention at evaluation: what of
the root's behaviour those two matrices learned).

Writes ``<out>.csv`` and ``<out>.md``; names the CPU. Every figure is from this run of this code.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from lightning.pytorch.callbacks import Callback

sys.path.insert(0, str(Path(__file__).resolve().parent))
from learning_curve import ROWS, _cpu, epoch_windows  # noqa: E402


def regression_slope(x: torch.Tensor, truth: torch.Tensor) -> float:
    """The least-squares slope through the origin of x on truth (same shapes): (x . truth) / (truth . truth);
    1 where x follows truth, 0 where it does not move with it."""
    return float((x * truth).sum() / (truth * truth).sum())


def root_errors(out: dict, obs: torch.Tensor, q_gt: torch.Tensor) -> dict:
    """Root-position figures (mm, means over windows and frames 1..T-1) of a rollout ``out`` (q, q_pred
    (B, T, 67), k_diag (B, T, 67) or absent) against the ground truth ``q_gt`` (B, T, 67), beside the
    observation ``obs`` (B, T, 67)."""
    from osdbench.core import state

    gt = state.root_position(q_gt)[:, 1:]
    res = {}
    for name, q in (("filtered", out["q"]), ("predicted", out.get("q_pred")), ("observed", obs)):
        if q is None:
            continue
        d = (state.root_position(q)[:, 1:] - gt) * 1000
        res[f"grp_{name}"] = float(d.norm(dim=-1).mean())
        res[f"horizontal_{name}"] = float(d[..., :2].norm(dim=-1).mean())
        res[f"vertical_{name}"] = float(d[..., 2].abs().mean())
        res[f"end_{name}"] = float(d[:, -1].norm(dim=-1).mean())
    path_gt = (state.root_position(q_gt)[:, 1:] - state.root_position(q_gt)[:, :1])[..., :2]
    for name, q in (("filtered", out["q"]), ("observed", obs)):
        path = (state.root_position(q)[:, 1:] - state.root_position(q)[:, :1])[..., :2]
        res[f"path_{name}"] = regression_slope(path, path_gt)
    if out.get("k_diag") is not None:
        k = state.root_position(out["k_diag"])[:, 1:]
        res.update({f"k_root_{ax}": float(k[..., i].mean()) for i, ax in enumerate("xyz")})
    if out.get("q_pred") is not None:
        innov = (state.root_position(obs) - state.root_position(out["q_pred"]))[:, 1:] * 1000
        res["innovation_root"] = float(innov.norm(dim=-1).mean())
        # how much of the true motion the prediction carries: its step q_{t|t-1} - q_{t-1|t-1} regressed on
        # the ground truth's step (1: the true velocity, 0: the body stands still)
        pred_step = state.root_position(out["q_pred"])[:, 1:] - state.root_position(out["q"])[:, :-1]
        gt_step = gt - state.root_position(q_gt)[:, :-1]
        res["step_gt"] = float(gt_step.norm(dim=-1).mean() * 1000)
        res["velocity_carried"] = regression_slope(pred_step, gt_step)
        # over the window's first 10 steps and from step 20 on: a start-up from rest, or a steady shortfall
        for part, sl in (("velocity_carried_first_10", slice(0, 10)), ("velocity_carried_from_20", slice(19, None))):
            p, g = pred_step[:, sl], gt_step[:, sl]
            res[part] = regression_slope(p, g) if g.shape[1] else float("nan")
        # the same for the joint angles: how much of the limbs' motion the prediction carries
        ja = state.joint_angles
        pj, gj = ja(out["q_pred"])[:, 1:] - ja(out["q"])[:, :-1], ja(q_gt)[:, 1:] - ja(q_gt)[:, :-1]
        res["joint_velocity_carried"] = regression_slope(pj, gj)
    return res


def constant_gain_grp(z: torch.Tensor, gt: torch.Tensor, step: torch.Tensor, gains) -> dict:
    """GRP (mm, frames 1..T-1) of x_t = K z_t + (1 - K)(x_{t-1} + step_t) from x_0 = z_0, per constant gain K of
    ``gains``, and of the observed roots z (B, T, 3) themselves (K = 1); gt (B, T, 3) the true roots, step
    (B, T-1, 3) the prediction's root steps."""
    res = {}
    for k in gains:
        x, errs = z[:, 0], []
        for f in range(1, gt.shape[1]):
            x = k * z[:, f] + (1 - k) * (x + step[:, f - 1])
            errs.append((x - gt[:, f]).norm(dim=-1))
        res[f"K={k:g}"] = float(torch.stack(errs, 1).mean() * 1000)
    res["K=1 (observation)"] = float((z - gt)[:, 1:].norm(dim=-1).mean() * 1000)
    return res


def fusion_ceiling(obs: torch.Tensor, q_gt: torch.Tensor, gains=(0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)) -> dict:
    """GRP (mm, frames 1..T-1) of the best a loop could do with a perfect prediction of the root's motion: a
    constant-gain fusion x_t = K obs_t + (1 - K)(x_{t-1} + true step), started, as the loop, from the
    observation's first frame; per gain K of ``gains`` (K = 1: the observation; K = 0: dead reckoning with the
    true velocity from the first observed position). ``obs``, ``q_gt`` (B, T, 67)."""
    from osdbench.core import state

    gt = state.root_position(q_gt).double()
    return constant_gain_grp(state.root_position(obs).double(), gt, gt[:, 1:] - gt[:, :-1], gains)


def odometry_steps(obs: torch.Tensor, contacts: torch.Tensor, subject: torch.Tensor | None) -> torch.Tensor:
    """The root steps (B, T-1, 3) of a body that moves by its observed legs: the observation's own root step
    minus the contact-weighted step of its feet (the stance foot held still in the world; of a foot's points, the
    one that moved least, the pivot a foot rolls over), so a drift of the observed root, which carries the feet
    with it, cancels; in flight (no foot down) the observation's step. (The pivot is picked in the world frame:
    right while the drift moves less in a frame than the foot's other points do.)
    ``obs`` (B, T, 67) on the sequences' bones ``subject`` (B, 26) (None: the average proxy), ``contacts``
    (B, T, 2) in [0, 1] (left foot first, as ``CONTACT_KEYPOINTS``): the weight of frame t-1 and t both."""
    from osdbench.core import state
    from osdbench.core.skeleton import CONTACT_KEYPOINTS
    from osdbench.simulators.kinematics import ForwardKinematics

    points = [k for foot in CONTACT_KEYPOINTS for k in foot]
    fk = ForwardKinematics(learn_bone_lengths=False)
    with torch.no_grad():
        feet = fk(obs.double(), tuple(points), subject=subject).reshape(*obs.shape[:2], 2, -1, 3)
    point_step = feet[:, 1:] - feet[:, :-1]                           # (B, T-1, 2, 3 points, 3)
    pivot = point_step.norm(dim=-1).argmin(-1)[..., None, None].expand(*point_step.shape[:3], 1, 3)
    foot_step = point_step.gather(3, pivot).squeeze(3)                # (B, T-1, 2, 3): the foot's pivot point
    w = (contacts[:, 1:] * contacts[:, :-1]).double().clamp(0.0, 1.0)  # (B, T-1, 2) down at both frames
    stance = (w[..., None] * foot_step).sum(2) / w.sum(2, keepdim=True).clamp_min(1e-6)
    down = w.amax(2, keepdim=True)
    root = state.root_position(obs).double()
    return (root[:, 1:] - root[:, :-1]) - down * stance


def odometry_ceiling(obs: torch.Tensor, q_gt: torch.Tensor, contacts: torch.Tensor, subject: torch.Tensor | None,
                     gains=(0.0, 0.05, 0.1, 0.2, 0.5), legs: torch.Tensor | None = None) -> dict:
    """GRP (mm, frames 1..T-1) of x_t = K obs_t + (1 - K)(x_{t-1} + the odometry step of :func:`odometry_steps`),
    from the observation's first frame, per constant gain K: what a loop whose prediction moves the root by the
    observed legs, with the ground truth's contacts, could reach (the ceiling's true step replaced by the legs').
    ``legs`` (B, T, 67): the states whose legs give the steps (default ``obs``; ``q_gt``: the odometry's own error
    on top of the first frame's)."""
    from osdbench.core import state

    step = odometry_steps(obs if legs is None else legs, contacts, subject)
    return constant_gain_grp(state.root_position(obs).double(), state.root_position(q_gt).double(), step, gains)


def offset_decomposition(obs: torch.Tensor, q_gt: torch.Tensor) -> dict:
    """How the observation's root error (B, T, 3 from ``obs``, ``q_gt`` (B, T, 67); frames 1..T-1, mm) splits
    within a window: GRP as it is; ``offset only`` the error were it the window's constant mean offset alone;
    ``without offset`` what is left with that offset removed; ``without offset + trend`` with a linear drift
    over the window removed too; ``frame 0's error``: what a loop that starts at the observation's first frame
    and then moves exactly with the truth keeps (the ceiling's K = 0)."""
    from osdbench.core import state

    e = (state.root_position(obs) - state.root_position(q_gt)).double()[:, 1:]  # (B, T-1, 3)
    t = torch.arange(e.shape[1], dtype=e.dtype) - (e.shape[1] - 1) / 2
    mean = e.mean(1, keepdim=True)
    slope = (e * t[None, :, None]).sum(1, keepdim=True) / (t ** 2).sum()
    first = (state.root_position(obs) - state.root_position(q_gt)).double()[:, :1]
    mm = lambda x: float(x.norm(dim=-1).mean() * 1000)  # noqa: E731
    return {"GRP": mm(e), "offset only": mm(mean.expand_as(e)), "without offset": mm(e - mean),
            "without offset + trend": mm(e - mean - slope * t[None, :, None]), "frame 0's error": mm(first)}


def write_ceiling(dm, dest: Path, cmd: str, lines: list[str]) -> None:
    """Append the ceiling section (:func:`fusion_ceiling` and :func:`offset_decomposition` on every training
    window and the evaluation windows of ``dm``) to the report ``lines`` and write ``dest``.md (a title and
    ``cmd`` first when ``lines`` is empty)."""
    from osdbench.plumbing.outputs import markdown_table

    if not lines:
        lines = ["# Root diagnosis: the ceiling (measured)", "", f"`{cmd}`; {_cpu()}.", ""]
    splits = (("train (all windows)", dm.train_set), (str(dm.cfg.dataset.get("evaluate_on", "test")), dm.test_set))

    def per_split(figures) -> pd.DataFrame:  # one row per split of figures(observation, q_gt)
        return pd.DataFrame([{"split": name, "windows": len(ds), **{k: round(v, 1) for k, v in
                             figures(ds.tensors["observation"], ds.tensors["q"]).items()}} for name, ds in splits])
    ceiling = per_split(fusion_ceiling)
    lines += ["## The ceiling: a perfect prediction of the root's motion", "",
              "GRP (mm) of x_t = K obs_t + (1 - K)(x_{t-1} + the true root step), from the observation's first "
              "frame, per constant gain K (`fusion_ceiling`): what fusing this observation with a prediction "
              "that knows the true velocity can reach.", "", markdown_table(ceiling), ""]
    odometry = pd.DataFrame([{"split": name, "windows": len(ds), "legs": legs, **{k: round(v, 1) for k, v in
                              odometry_ceiling(ds.tensors["observation"], ds.tensors["q"], ds.tensors["contacts"],
                                               ds.tensors.get("bone_log_scale"),
                                               legs=ds.tensors["q"] if legs == "ground truth" else None).items()}}
                             for name, ds in splits for legs in ("observation", "ground truth")])
    lines += ["## A root moved by the observed legs", "",
              "GRP (mm) of x_t = K obs_t + (1 - K)(x_{t-1} + the odometry step), from the observation's first frame "
              "(`odometry_ceiling`): the stance foot, by the ground truth's contacts, held still in the world, so "
              "the root moves by the observation's legs and a drift of its root cancels -- what planting the feet "
              "(`dynamics.contacts.no_slip`) could give a loop that otherwise followed this observation. `legs: ground "
              "truth`: the steps from the true legs instead (the first frame's error and the odometry's own: the "
              "pivot is a point, not the sole, and the contact labels).", "",
              markdown_table(odometry), ""]
    parts = per_split(offset_decomposition)
    lines += ["## What the observation's global error is made of", "",
              "The observation's root error (mm, frames 1..T-1) split within each window "
              "(`offset_decomposition`): `offset only`, the window's constant mean offset; `without offset`, what "
              "is left once it is removed; `without offset + trend`, a linear drift over the window removed too; "
              "`frame 0's error`, what a loop started at the observation's first frame keeps even if it then "
              "moves exactly with the truth.", "", markdown_table(parts), ""]
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.with_suffix(".md").write_text("\n".join(lines))


def subject_groups(ds) -> dict[str, np.ndarray]:
    """Window indices of a cmu window dataset ``ds`` per CMU subject (its clips' ``subject`` in the shipped
    asset), with each subject's bone scale in the key (``overall_bone_scale``, the mean over its clips)."""
    from osdbench.data import cmu
    from osdbench.data.schema import overall_bone_scale

    meta = {s.meta["name"]: s.meta for s in cmu.load_asset(cmu.asset_path())}
    clip = [str(n).split("@")[0].split("~")[0] for n in ds.names]
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(clip):
        groups.setdefault(str(meta[c]["subject"]), []).append(i)
    scale = {u: np.mean([overall_bone_scale(meta[clip[i]]) for i in idx]) for u, idx in groups.items()}
    return {f"{u} (s {scale[u]:.3f})": np.asarray(idx) for u, idx in sorted(groups.items(), key=lambda g: scale[g[0]])}


def with_identity_root_ch(system):
    """``system`` with the root-position rows (x, y, z) of its learned H and C set to the identity's (in place;
    a row without them is returned as it is): the innovation C q_hat - H q_pred then compares the root positions
    as they are, with no learned scale."""
    from osdbench.core import state

    if getattr(system, "C", None) is None:
        return system
    eye = torch.eye(state.Q_DIM)[state.ROOT_POS]
    with torch.no_grad():
        system.C[state.ROOT_POS] = eye
        system.H[state.ROOT_POS] = eye
    return system


def score_runs(run_dirs: list[str], n: int, dest: Path, cmd: str, draws: int = 1, by_subject: bool = False,
               identity_root_ch: bool = False) -> int:
    """Score trained run folders (their own configs: data, split, row) on their evaluation windows and write
    ``dest``.md / .csv: one line per run. ``draws`` > 1: also MPJPE / MPJPE-G / GRP under that many draws of the
    evaluation clips' observation noise (``dataset.eval_draws``; the weights are the runs' own), beside
    the observation's, and a line per row (the runs' parent folder) over its seeds."""
    from omegaconf import OmegaConf

    from osdbench.core import state
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.outputs import markdown_table
    from osdbench.training.evaluate import evaluate, summarize
    from osdbench.training.runner import load_system, run_config

    rows, observed, windows_of, by_subject_rows = [], {}, {}, []
    for d in run_dirs:
        cfg = run_config(d)
        system = load_system(d)
        key = (OmegaConf.to_yaml(cfg.dataset), OmegaConf.to_yaml(cfg.observation))
        if key not in windows_of:
            dm = MotionDataModule(cfg)
            dm.setup()
            windows_of[key] = dm.test_set
        r = {"run": d, **{k: round(v, 3) for k, v in score(system, windows_of[key].tensors, n).items()}}
        if identity_root_ch and getattr(system, "C", None) is not None:
            c_over_h = (system.C.diagonal() / system.H.diagonal())[state.ROOT_POS]
            r.update({f"C/H root {ax}": round(float(v), 4) for ax, v in zip("xyz", c_over_h)})
            reset = score(with_identity_root_ch(load_system(d)), windows_of[key].tensors, n)
            r.update({f"{k} (identity root H, C)": round(reset[k], 3) for k in ("grp_filtered", "path_filtered")})
        if by_subject and cfg.dataset.name == "cmu":  # every window of each subject (not the first n)
            for group, idx in subject_groups(windows_of[key]).items():
                sub = {k: v[torch.from_numpy(idx)] for k, v in windows_of[key].tensors.items()}
                g = score(system, sub, len(idx))
                by_subject_rows.append({"run": d, "subject": group, "windows": len(idx),
                                        **{k: round(g[k], 3) for k in ("grp_filtered", "grp_observed",
                                                                       "path_filtered", "path_observed")}})
        if draws > 1:  # the same weights on `draws` draws of the evaluation clips' noise (dataset.eval_draws)
            c = OmegaConf.merge(cfg, {"dataset": {"eval_draws": draws}})
            key = (OmegaConf.to_yaml(c.dataset), OmegaConf.to_yaml(c.observation))
            if key not in observed:  # those windows, and the observation's own scores on them
                dk = MotionDataModule(c)
                dk.setup()
                observed[key] = (dk.test_set, summarize(evaluate(_observation_system(), dk.test_set)[0]))
            windows, o = observed[key]
            m = summarize(evaluate(system, windows)[0])
            for metric in ("mpjpe", "mpjpe_g", "grp"):
                r[f"{metric} ({draws} draws)"] = round(m[metric]["mean"], 3)
                r[f"{metric} ratio ({draws} draws)"] = round(m[metric]["mean"] / o[metric]["mean"], 3)
        rows.append(r)
        print(rows[-1], flush=True)
    df = pd.DataFrame(rows)
    dest.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(dest.with_suffix(".csv"), index=False)
    cols = ["run", *[c for c in df.columns if c.startswith(("grp_", "k_root_x", "velocity", "joint_velocity",
                                                             "path_", "C/H")) or "draws" in c
                     or "identity" in c]]
    lines = ["# Root diagnosis of trained runs (measured)", "",
             f"`{cmd}`; the first {n} evaluation windows (the draws' columns: all of them); {_cpu()}.", "",
             markdown_table(df[cols]), ""]
    if draws > 1:
        df["row"] = [Path(d).parent.name for d in df["run"]]
        g = df.groupby("row", sort=False)[[c for c in df.columns if "draws" in c]]
        mean, std = g.mean(), g.std(ddof=0)
        per_row = mean.round(3).astype(str) + " ± " + std.round(3).astype(str)
        lines += ["## Per row: mean ± std over its seeds", "", markdown_table(per_row.reset_index()), ""]
    if by_subject_rows:
        sub = pd.DataFrame(by_subject_rows)
        sub.to_csv(dest.with_name(dest.name + "_by_subject.csv"), index=False)
        sub["row"] = [Path(d).parent.name for d in sub["run"]]
        per = sub.groupby(["row", "subject"], sort=False)[["windows", "grp_filtered", "grp_observed",
                                                          "path_filtered", "path_observed"]].mean()
        per["grp ratio"] = per["grp_filtered"] / per["grp_observed"]
        lines += ["## Per subject: mean over the runs of each row (every window of the subject; s: its bone scale)",
                  "", markdown_table(per.round(3).reset_index()), ""]
    dest.with_suffix(".md").write_text("\n".join(lines))
    return 0


def _observation_system():
    """The observation as it is (the TRACE row: filter=none, dynamics=none)."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    return OSDSystem.from_config(compose(["filter=none", "dynamics=none"])).eval()


def first_draw(ds) -> dict:
    """The tensors of a window dataset's windows of observation draw 0 (its clips as first drawn)."""
    keep = torch.from_numpy(np.flatnonzero(ds.draws == 0))
    return {k: v[keep] for k, v in ds.tensors.items()}


def score(system, tens, n: int) -> dict:
    was = system.training
    system.eval()
    subject = tens["bone_log_scale"][:n] if "bone_log_scale" in tens else None
    valid = tens["valid"][:n] if "valid" in tens else None
    with torch.no_grad():
        out = system.rollout(tens["observation"][:n], valid, subject)
        read = system.sized_observation(tens["observation"][:n], subject)  # what the row reads (model.root_scale)
    system.train(was)
    return root_errors(out, read, tens["q"][:n])


class RootProbe(Callback):
    """Scores the module's system on the training and validation windows at each step of ``steps``."""

    def __init__(self, steps, splits: dict, n: int):
        self.steps, self.splits, self.n = steps, splits, n
        self.records: list[dict] = []
        self.t0 = time.perf_counter()

    def record(self, system, step: int) -> None:
        for split, tens in self.splits.items():
            r = {"step": step, "split": split, "train_s": round(time.perf_counter() - self.t0, 1),
                 **{k: round(v, 3) for k, v in score(system, tens, self.n).items()}}
            self.records.append(r)
            print(", ".join(f"{k} {v}" for k, v in r.items()), flush=True)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        step = int(trainer.global_step)
        if step in self.steps and not any(r["step"] == step for r in self.records):
            self.record(pl_module.system, step)
        if step >= self.steps[-1]:
            trainer.should_stop = True


def main() -> int:
    import lightning as L

    from osdbench.data.datamodule import MotionDataModule
    from osdbench.plumbing.config import compose
    from osdbench.plumbing.outputs import markdown_table
    from osdbench.training.lightning_module import OSDModule
    from osdbench.training.runner import train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--row", default="OSDCap", choices=list(ROWS))
    ap.add_argument("--steps", default="0,25,50,100,200")
    ap.add_argument("--windows", type=int, default=64, help="windows of each split rolled (the first N)")
    ap.add_argument("--runs-dir", default="runs")
    ap.add_argument("--out", default="reports/root_diagnosis")
    ap.add_argument("--runs", nargs="+", default=None, metavar="RUN_DIR",
                    help="no training: score these trained runs (their own configs) instead")
    ap.add_argument("--draws", type=int, default=1, help="with --runs: also score under this many draws of the "
                    "evaluation clips' observation noise (dataset.eval_draws=N)")
    ap.add_argument("--by-subject", action="store_true", help="with --runs on cmu runs: also per CMU subject")
    ap.add_argument("--identity-root-ch", action="store_true", help="with --runs: also score each run with the "
                    "root-position rows of its learned H and C at the identity")
    ap.add_argument("--ceiling-only", action="store_true", help="no training: only the ceiling section "
                    "(fusion_ceiling) for the data the overrides select, e.g. dataset.window=100")
    ap.add_argument("overrides", nargs="*", help="config overrides (e.g. profile=smoke)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.runs:
        return score_runs(a.runs, a.windows, Path(a.out), "python tools/root_diagnosis.py " + " ".join(sys.argv[1:]),
                          draws=a.draws, by_subject=a.by_subject, identity_root_ch=a.identity_root_ch)
    steps = sorted({int(s) for s in a.steps.split(",")})
    # dataset=cmu's validation subjects unless the overrides pick a dataset (``--ceiling-only dataset=synthetic``:
    # a property of the observation, no training, so its test split is as good as any)
    data = [] if any(o.startswith("dataset=") for o in a.overrides) else ["dataset=cmu", "dataset.evaluate_on=val"]
    base = [*data, *ROWS[a.row], *a.overrides]
    cfg0 = compose(base)
    dm = MotionDataModule(cfg0)
    dm.setup()
    if a.ceiling_only:
        write_ceiling(dm, Path(a.out), "python tools/root_diagnosis.py " + " ".join(sys.argv[1:]), [])
        return 0
    per_epoch = math.ceil(len(epoch_windows(dm)) / int(cfg0.trainer.batch_size))
    epochs = max(1, math.ceil(steps[-1] / per_epoch))
    cfg = compose([*base, f"trainer.max_epochs={epochs}", f"trainer.milestones=[{epochs + 1}]",
                   f"name=root_diagnosis/{Path(a.out).name}/" + "".join(ch for ch in a.row if ch.isalnum())])
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    module = OSDModule(cfg)
    fresh = MotionDataModule(compose([*base, f"dataset.seed={int(cfg0.dataset.seed) + 1}"]))
    fresh.setup()
    splits = {"train": first_draw(dm.train_set), "train, fresh draw": first_draw(fresh.train_set),
              "val": dm.test_set.tensors}
    probe = RootProbe(steps, splits, a.windows)
    t0 = time.perf_counter()
    if 0 in steps:
        probe.record(module.system, 0)
    out = Path(a.runs_dir) / cfg.name
    out.mkdir(parents=True, exist_ok=True)
    for f in (out / "checkpoints").glob("*.ckpt"):
        f.unlink()
    train(cfg, module, dm, out, progress=False, observers=[probe])
    df = pd.DataFrame(probe.records)
    dest = Path(a.out)
    dest.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(dest.with_suffix(".csv"), index=False)
    cmd = "python tools/root_diagnosis.py " + " ".join(sys.argv[1:])
    cols = ["step", "split", *[c for c in df.columns if c.startswith(("grp_", "k_root", "innovation", "step_",
                                                                      "velocity"))]]
    lines = ["# Root diagnosis (measured)", "",
             f"`{cmd}`: row {a.row}, one training, the first {a.windows} windows of each split; {_cpu()}, "
             f"1 torch thread, {time.perf_counter() - t0:.0f} s. mm over frames 1..T-1; all columns in "
             f"`{dest.with_suffix('.csv').name}`.", "", markdown_table(df[cols]), ""]
    write_ceiling(dm, dest, cmd, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
