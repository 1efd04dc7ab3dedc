"""``osdbench data build|show|check|calibrate``.

* ``build``: generate (or load) the dataset and cache it; prints sizes and build time.
* ``check``: for a real dataset (h36m, fit3d, sportspose), read every recording its protocol expects
  without fitting it and report per subject / action / camera what is present, missing or
  inconsistent; exits 1 with the fix for each problem.
* ``show``: summary table (sequences, frames, per-family counts, the observation's error metrics vs GT,
  contact-rule agreement) and a PNG of one window (GT vs observed keypoints, feet height, contacts).
* ``calibrate``: fit the TRACE-like observation model's parameters with Optuna so the raw observation
  scored against GT on the synthetic test split matches the paper's TRACE row; writes
  ``reports/calibration.md`` and ``reports/calibration.yaml`` (paste its values into
  ``configs/observation/trace_like.yaml`` to make them the defaults).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from osdbench.config import compose
from osdbench.data.contacts import contact_labels
from osdbench.data.datasets import load_dataset, split, summary_counts
from osdbench.data.datamodule import windows_for
from osdbench.metrics import POSE_METRICS, compute_metrics
from osdbench.simulators.kinematics import ForwardKinematics
from osdbench import outputs

#: the paper's TRACE row (Table 1, Human3.6M): the calibration target
TRACE_TARGET = {"mpjpe": 78.1, "mpjpe_g": 152.7, "mpjpe_pa": 62.5, "pck": 88.3, "grp": 125.9, "accel": 19.2}


def observation_metrics(windows) -> dict[str, float]:
    """Raw-observation metrics (means) of a WindowDataset, with the proxy's default bone lengths."""
    fk = ForwardKinematics()
    t = windows.tensors
    pred = fk(t["observation"])
    m = compute_metrics(pred, t["keypoints"], t["contacts"], POSE_METRICS)
    return {k: float(v.mean()) for k, v in m.items()}


def build(cfg) -> int:
    t0 = time.perf_counter()
    seqs = load_dataset(cfg, rebuild=bool(cfg.get("rebuild", False)))
    c = summary_counts(seqs)
    from osdbench.data.datasets import cache_path

    print(f"{cfg.dataset.name}: {c['sequences']} sequences, {c['frames']} frames, "
          f"{time.perf_counter() - t0:.1f}s; cache {cache_path(cfg)}")
    return 0


def check(cfg) -> int:
    import pandas as pd

    from osdbench.data.real import check as check_entries
    from osdbench.registry import DATASETS

    builder = DATASETS.get(cfg.dataset.name)
    if not hasattr(builder, "entries"):
        raise ValueError(f"`data check` reads real datasets' folders (h36m, fit3d, sportspose); "
                         f"dataset={cfg.dataset.name} is generated or shipped: use `osdbench data show`")
    rows, problems = check_entries(builder.entries(cfg))
    df = pd.DataFrame(rows).fillna("")
    print(f"dataset {cfg.dataset.name} at {cfg.dataset.root}: {len(df)} recordings expected by the protocol")
    print(df.to_string(index=False))
    counts = df["status"].value_counts().to_dict()
    print("summary: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    if problems:
        print(f"\n{len(problems)} problem(s):")
        for p in problems:
            print(f"- {p}")
        return 1
    return 0


def show(cfg) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    seqs = load_dataset(cfg)
    rows = []
    for part in ("train", "test"):
        try:
            ss = split(seqs, part)
        except ValueError:
            continue
        c = summary_counts(ss)
        w = windows_for(ss, cfg)
        m = observation_metrics(w)
        agree = float(np.mean([np.mean(contact_labels(s.keypoints[:: max(1, int(round(s.fps / 25)))])
                                       == s.contacts[:: max(1, int(round(s.fps / 25)))]) for s in ss]))
        rows.append({"split": part, "sequences": c["sequences"], "frames": c["frames"], "windows": len(w),
                     **{f"n_{k}": v for k, v in sorted(c["families"].items())},
                     **{f"obs_{k}": round(v, 1) for k, v in m.items()},
                     "contact_rule_agreement_%": round(100 * agree, 1)})
    df = pd.DataFrame(rows).set_index("split").T
    print(f"dataset {cfg.dataset.name} (observation vs ground truth; mm, %, mm/frame^2)")
    print(df.to_string())
    w = windows_for(split(seqs, "test"), cfg)
    t = w.tensors
    fk = ForwardKinematics()
    obs_kp = fk(t["observation"][:1])[0].numpy()
    gt_kp = t["keypoints"][0].numpy()
    fig = plt.figure(figsize=(12, 4))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    for kp, col, lab in ((gt_kp, "tab:red", "ground truth"), (obs_kp, "tab:purple", "observation")):
        for f in (0, len(kp) // 2, len(kp) - 1):
            ax.scatter(*kp[f].T, s=6, color=col, label=lab if f == 0 else None)
    ax.set(title=w.names[0], xlabel="x", ylabel="y", zlabel="z")
    ax.legend(fontsize=7)
    time_s = np.arange(len(gt_kp)) / float(cfg.dataset.fps)
    ax2 = fig.add_subplot(1, 3, 2)
    for k, lab in ((4, "left"), (9, "right")):
        ax2.plot(time_s, gt_kp[:, k, 2], label=f"{lab} foot (GT)")
        ax2.plot(time_s, obs_kp[:, k, 2], "--", label=f"{lab} foot (obs)")
    ax2.set(title="foot height [m]", xlabel="time [s]")
    ax2.legend(fontsize=7)
    ax3 = fig.add_subplot(1, 3, 3)
    ax3.step(time_s, t["contacts"][0, :, 0].numpy() + 1.1, label="left contact")
    ax3.step(time_s, t["contacts"][0, :, 1].numpy(), label="right contact")
    ax3.set(title="contact labels", xlabel="time [s]", yticks=[])
    ax3.legend(fontsize=7)
    fig.tight_layout()
    out = Path(cfg.reports_dir) / f"data_{cfg.dataset.name}.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    outputs.save_figure(fig, out, dpi=100)
    plt.close(fig)
    print(f"wrote {out}")
    return 0


CALIBRATED = ("jitter", "root_jitter", "depth_drift", "lateral_drift", "pose_bias", "burst_rate",
              "burst_magnitude", "float_height", "root_rot_noise", "root_flip_rate")
RANGES = {"jitter": (0.001, 0.05), "root_jitter": (0.0005, 0.03), "depth_drift": (0.02, 0.5),
          "lateral_drift": (0.005, 0.2), "pose_bias": (0.01, 0.2), "burst_rate": (0.02, 1.0),
          "burst_magnitude": (0.05, 0.8), "float_height": (0.0, 0.08), "root_rot_noise": (0.002, 0.12),
          "root_flip_rate": (0.0, 0.1)}


def calibrate(cfg, trials: int = 60) -> int:
    """Optuna fit of the observation parameters to the paper's TRACE row on the synthetic test split."""
    import optuna
    import yaml

    from osdbench.data import observation as obs_model
    from osdbench.data.schema import Sequence
    from osdbench.data.synthetic import GENERATION_FPS, generate_clip

    if cfg.dataset.name != "synthetic":
        raise ValueError("calibration runs on dataset=synthetic (the dataset the observation model serves)")
    dcfg = cfg.dataset
    rng = np.random.default_rng(int(dcfg.seed) + 999)  # a calibration set separate from the benchmark's
    clips = []
    for _subject in range(4):
        scale = 1.0 + rng.uniform(-1, 1) * float(dcfg.bone_scale_range)
        for fam in dcfg.families:
            for _ in range(2):
                crng = np.random.default_rng(rng.integers(1 << 62))
                q, kp, c, _ = generate_clip(fam, crng, scale, float(dcfg.clip_seconds))
                clips.append((q, kp, c, int(crng.integers(1 << 62))))
    base = OmegaConf.to_container(cfg.observation, resolve=True)

    def score(params) -> tuple[float, dict]:
        ocfg = dict(base, **params)
        seqs = []
        for q, kp, c, seed in clips:
            q_hat, _ = obs_model.observe(q, np.random.default_rng(seed), GENERATION_FPS, ocfg)
            seqs.append(Sequence(q, kp, q_hat, c, GENERATION_FPS, {}))
        m = observation_metrics(windows_for(seqs, cfg))
        loss = sum(((m[k] - v) / v) ** 2 for k, v in TRACE_TARGET.items())
        return loss, m

    def objective(trial):
        params = {k: trial.suggest_float(k, *RANGES[k], log=RANGES[k][0] > 0) for k in CALIBRATED}
        loss, m = score(params)
        trial.set_user_attr("metrics", m)
        return loss

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    Path(cfg.runs_dir).mkdir(parents=True, exist_ok=True)
    storage = f"sqlite:///{Path(cfg.runs_dir).resolve() / 'calibration.db'}"
    study = optuna.create_study(study_name="observation-calibration", storage=storage, direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=0), load_if_exists=True)
    if len(study.trials) == 0:
        study.enqueue_trial({k: float(base[k]) for k in CALIBRATED})  # start from the current defaults
    t0 = time.perf_counter()
    study.optimize(objective, n_trials=trials, show_progress_bar=True)
    best = study.best_trial
    m = best.user_attrs["metrics"]
    out = Path(cfg.reports_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = {k: round(float(v), 5) for k, v in best.params.items()}
    outputs.write_text(out / "calibration.yaml", yaml.safe_dump(params, sort_keys=False))
    lines = ["# Observation-model calibration", "",
             f"`osdbench data calibrate --trials {trials}`: Optuna TPE, {len(study.trials)} trials in total "
             f"({time.perf_counter() - t0:.0f}s this run), objective = sum of squared relative errors to the "
             "paper's TRACE row (Table 1), on a calibration set of 4 synthetic subjects x 6 families x 2 clips "
             "(separate seeds from the benchmark), 25 Hz windows as in the benchmark.", "",
             "| metric | raw observation (calibrated) | paper TRACE | ratio |", "|---|---|---|---|"]
    for k, v in TRACE_TARGET.items():
        lines.append(f"| {k} | {m[k]:.1f} | {v} | {m[k] / v:.2f} |")
    lines += ["", "Parameters (now the defaults in `configs/observation/trace_like.yaml`):", "", "```yaml",
              yaml.safe_dump(params, sort_keys=False).strip(), "```", ""]
    outputs.write_text(out / "calibration.md", "\n".join(lines))
    print("\n".join(lines))
    print(json.dumps({"best_loss": best.value}))
    return 0


def retarget_cmu(cfg, mocap_root: str) -> int:
    import shutil

    from osdbench.data.cmu import asset_path, retarget

    root = Path(mocap_root)
    if not (root / "manifest.json").exists():
        raise FileNotFoundError(f"{root}/manifest.json not found: pass --mocap-root pointing at the CMU clips "
                                "folder (shared/data/mocap of this project)")
    out = asset_path()
    t0 = time.perf_counter()
    report = retarget(root, out)
    for lic in sorted((root / "licenses").glob("*.txt")):
        shutil.copy(lic, out.parent / lic.name)
    lines = ["# CMU retargeting residuals", "",
             f"`osdbench data retarget-cmu` ({time.perf_counter() - t0:.0f}s): mean keypoint error of the fitted "
             "proxy against the matched source keypoints, per clip (25 Hz).", "",
             "| clip | frames (25 Hz) | residual [mm] | fit time [s] |", "|---|---|---|---|"]
    lines += [f"| {r['clip']} | {r['frames_25hz']} | {r['residual_mm']} | {r['seconds']} |" for r in report]
    lines += ["", f"Asset: `{out.name}`, {out.stat().st_size / 1024:.0f} KiB."]
    rep = Path(cfg.reports_dir) / "cmu_retargeting.md"
    rep.parent.mkdir(parents=True, exist_ok=True)
    outputs.write_text(rep, "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def main(action: str, overrides: list[str], trials: int = 60, mocap_root: str = "../shared/data/mocap") -> int:
    cfg = compose(overrides)
    if action == "retarget-cmu":
        return retarget_cmu(cfg, mocap_root)
    with torch.no_grad():  # a context, not a global switch: the caller's autograd state is left as it was
        if action == "build":
            return build(cfg)
        if action == "show":
            return show(cfg)
        if action == "check":
            return check(cfg)
        return calibrate(cfg, trials)
