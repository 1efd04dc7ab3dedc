"""``osdbench data build|show|check|calibrate``.

* ``build``: generate (or load) the dataset and cache it; prints sizes and build time.
* ``check``: for a real dataset (h36m, fit3d, sportspose), read every recording its protocol expects
  without fitting it and report per subject / action / camera what is present, missing or
  inconsistent; exits 1 with the fix for each problem.
* ``show``: summary table (sequences, frames, per-family counts, the observation's error metrics vs GT,
  contact-rule agreement) and a PNG of one window (GT vs observed keypoints, feet height, contacts).
* ``calibrate``: fit the TRACE-like observation model to the paper's TRACE rows (Tables 1 and 5) and,
  with ``--learned-trials``, its systematic share to cKF 1/1 of Table 4 (:mod:`osdbench.jobs.calibration`);
  writes ``reports/calibration_<dataset>.md`` and ``reports/calibration_<dataset>.yaml`` (paste its values into
  ``configs/observation/trace_like.yaml`` to make them the defaults; the shipped ones are dataset=cmu's).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from osdbench.data.contacts import contact_labels
from osdbench.data.datamodule import windows_for
from osdbench.data.datasets import load_dataset, split, summary_counts
from osdbench.jobs.calibration import observation_metrics
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose
from osdbench.simulators.kinematics import ForwardKinematics


def build(cfg) -> int:
    t0 = time.perf_counter()
    seqs = load_dataset(cfg, rebuild=bool(cfg.get("rebuild", False)))
    c = summary_counts(seqs)
    from osdbench.data.datasets import cache_path

    print(f"{cfg.dataset.name}: {c['sequences']} sequences, {c['frames']} frames, "
          f"{time.perf_counter() - t0:.1f}s; cache {cache_path(cfg)}")
    if any(FIT_COLUMNS[0] in s.meta for s in seqs):
        write_fit_report(cfg, seqs)
    return 0


#: the ground-truth fit of a real recording, as ``data.real.ground_truth`` records it in the sequence's meta
FIT_COLUMNS = ("ik_residual_mm", "stance_floor_mm", "stance_floor_p95_mm", "below_floor_mm", "contact_agreement_%",
               "contacts_from")


def write_fit_report(cfg, seqs) -> Path:
    """``reports/<dataset>_ground_truth_fit.md``: per recording, the IK residual, where the fitted feet sit
    during the measured stance and how their contact labels agree with it."""
    import pandas as pd

    df = pd.DataFrame([{"recording": s.meta.get("name", ""), "split": s.meta.get("split", ""),
                        "clock": s.meta.get("clock", ""), **{k: s.meta.get(k) for k in FIT_COLUMNS}} for s in seqs])
    lines = [f"# Ground-truth fit: {cfg.dataset.name}", "",
             "`osdbench data build`: the proxy fitted to the dataset's joints (osdbench/data/ik.py, "
             "`dataset.ik_feet`). `ik_residual_mm`: mean distance to the measured joints; `stance_floor_*`: "
             "the lowest fitted foot point's distance to the floor on frames where the measured joints put the "
             "foot down (mean, 95th percentile); `below_floor_mm`: the deepest foot point under the floor; "
             "`contact_agreement_%`: the paper's contact rule on the fitted feet vs that measured stance; "
             "`contacts_from`: which of the two labels the sequence (fitted feet unless they fail "
             "`ik_feet.accept_*`).", "", outputs.markdown_table(df), ""]
    path = Path(cfg.reports_dir) / f"{cfg.dataset.name}_ground_truth_fit.md"
    outputs.write_text(path, "\n".join(lines))
    print(df.to_string(index=False))
    print(f"wrote {path}")
    return path


def check(cfg) -> int:
    import pandas as pd

    from osdbench.data.real import check as check_entries
    from osdbench.plumbing.registry import DATASETS

    builder = DATASETS.get(cfg.dataset.name)
    if not hasattr(builder, "entries"):
        raise ValueError(f"`data check` reads real datasets' folders (h36m, fit3d, sportspose); "
                         f"dataset={cfg.dataset.name} is generated or shipped: use `osdbench data show`")
    rows, problems = check_entries(builder.entries(cfg))
    df = pd.DataFrame(rows).fillna("")
    print(f"dataset {cfg.dataset.name} at {cfg.dataset.root}: {len(df)} recordings expected by the protocol")
    traces = df.pop("trace_file") if "trace_file" in df else pd.Series(dtype=str)
    print(df.to_string(index=False))
    folders = traces[traces != ""].map(lambda p: str(_trace_folder(Path(p)))).value_counts()
    for folder, n in folders.items():
        print(f"TRACE results: {n} file(s) under {folder}")
    counts = df["status"].value_counts().to_dict()
    print("summary: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    if problems:
        print(f"\n{len(problems)} problem(s):")
        for p in problems:
            print(f"- {p}")
        return 1
    return 0


def _trace_folder(path: Path) -> Path:
    """The ``TRACE_results`` folder a TRACE file lies in (its parent when none is named so)."""
    return next((p for p in path.parents if p.name == "TRACE_results"), path.parent)


def minutes_by_kind(seqs) -> dict[str, float]:
    """Minutes of motion per kind (each sequence's ``action``), kinds in name order, to 0.1 min."""
    minutes: dict[str, float] = {}
    for s in seqs:
        kind = str(s.meta.get("action", "?"))
        minutes[kind] = minutes.get(kind, 0.0) + s.n_frames / s.fps / 60
    return {k: round(v, 1) for k, v in sorted(minutes.items())}


def show(cfg) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    seqs = load_dataset(cfg)
    parts = [("train", seqs, "train"), ("test", seqs, "test")]
    if OmegaConf.select(cfg, "dataset.val_subjects") and str(cfg.dataset.get("evaluate_on", "test")) == "test":
        # the validation subjects are left out of a test-split build: their clips come from the validation build
        parts.insert(1, ("val", load_dataset(OmegaConf.merge(cfg, {"dataset": {"evaluate_on": "val"}})), "test"))
    rows = []
    for part, source, which in parts:
        try:
            ss = split(source, which)
        except ValueError:
            continue
        c = summary_counts(ss)
        w = windows_for(ss, cfg)
        m = observation_metrics(w, skeleton=str(cfg.model.skeleton))
        agree = float(np.mean([np.mean(contact_labels(s.keypoints[:: max(1, int(round(s.fps / 25)))])
                                       == s.contacts[:: max(1, int(round(s.fps / 25)))]) for s in ss]))
        subjects = sorted({str(s.meta["subject"]) for s in ss if "subject" in s.meta})
        rows.append({"split": part, "sequences": c["sequences"], "frames": c["frames"],
                     "minutes": round(sum(s.n_frames / s.fps for s in ss) / 60, 1),
                     "subjects": " ".join(subjects) if len(subjects) <= 12 else f"{len(subjects)} subjects",
                     "windows": len(w),
                     **{f"n_{k}": v for k, v in sorted(c["families"].items())},
                     **{f"min_{k}": v for k, v in minutes_by_kind(ss).items()},
                     **{f"obs_{k}": round(v, 1) for k, v in m.items()},
                     "contact_rule_agreement_%": round(100 * agree, 1)})
    df = pd.DataFrame(rows).set_index("split")
    counts = sorted(c for c in df.columns if c.startswith(("n_", "min_")))
    df[counts] = df[counts].fillna(0)  # a kind a split lacks: none of it there
    for c in counts:
        if c.startswith("n_"):
            df[c] = df[c].astype(int)
    counts.sort(key=lambda c: (not c.startswith("n_"), c))
    last = ["contact_rule_agreement_%"]
    df = df[[c for c in df.columns if not c.startswith(("n_", "min_", "obs_")) and c not in last] + counts
            + [c for c in df.columns if c.startswith("obs_")] + last].T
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


def retarget_cmu(cfg, mocap_root: str, only: list[str] | None = None, force: bool = False) -> int:
    """Refit the shipped CMU asset from ``mocap_root``; a full refit replaces the existing asset only with
    ``force``, and keeps a copy of it (and of its manifest) under ``assets/.backups/<UTC time>/`` first."""
    import shutil

    from osdbench.data.cmu import asset_path, read_sources_manifest, retarget, retargeting_report

    root = Path(mocap_root)
    if not (root / "manifest.json").exists():
        raise FileNotFoundError(f"{root}/manifest.json not found: gather the CMU clips with `python "
                                "tools/gather_cmu.py --out data/cmu_sources ...` (docs/data.md) and pass "
                                "--mocap-root data/cmu_sources")
    read_sources_manifest(root)  # a damaged or empty manifest is refused before anything is replaced
    out = asset_path()
    if out.exists() and not only:
        if not force:
            raise ValueError(f"{out}: the shipped asset would be replaced by the clips of {root} alone; pass --force "
                             "to replace it (a copy is kept in assets/.backups/), or --only FILE ... to refit some "
                             "clips and keep the others")
        from osdbench.data.cmu import MANIFEST

        backup = out.parent / ".backups" / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        backup.mkdir(parents=True, exist_ok=True)
        for kept in (out, out.parent / MANIFEST):
            if kept.exists():
                shutil.copy2(kept, backup / kept.name)
        print(f"kept the asset it replaces at {backup}", flush=True)
    t0 = time.perf_counter()
    report = retarget(root, out, cfg.dataset, only)
    for lic in sorted((root / "licenses").glob("*.txt")):
        shutil.copy(lic, out.parent / lic.name)
    text = retargeting_report(report, cfg.dataset, time.perf_counter() - t0, out, only)
    rep = Path(cfg.reports_dir) / "cmu_retargeting.md"
    rep.parent.mkdir(parents=True, exist_ok=True)
    outputs.write_text(rep, text)
    print(text)
    return 0


def main(action: str, overrides: list[str], trials: int = 300, mocap_root: str = "data/cmu_sources",
         learned_trials: int = 0, only: list[str] | None = None, force: bool = False) -> int:
    if action == "retarget-cmu":  # the retargeting settings are the cmu dataset's
        return retarget_cmu(compose(["dataset=cmu", *overrides]), mocap_root, only, force=force)
    cfg = compose(overrides)
    with torch.no_grad():  # a context, not a global switch: the caller's autograd state is left as it was
        if action == "build":
            return build(cfg)
        if action == "show":
            return show(cfg)
        if action == "check":
            return check(cfg)
    from osdbench.jobs.calibration import calibrate

    return calibrate(cfg, overrides, trials, learned_trials)
