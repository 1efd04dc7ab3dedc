"""`osdbench refine` round trip on CMU clips: ground truth -> TRACE-like observation -> refine -> metrics.

    python tools/refine_roundtrip.py RUN_DIR [--clips 07_01 01_01] [--out reports/refine_roundtrip]

For each clip: the observation the run's observation model gives it (the ``cmu`` dataset with the run's
``observation`` config and seed, so a held-out clip's observation is the benchmark's), saved as a (T, 67)
states ``.npz``, refined by ``osdbench.jobs.refine.refine`` exactly as the CLI does, then scored against the
clip's ground truth over the whole clip (frame 0 excluded, the benchmark's protocol): the input (the
grounded observation refine read) and the refined output with each ``--ground`` mode, side by side.
Writes ``<out>.csv`` and
``<out>.md``; the BVH of each refined clip is read back with ``bvhio`` and its joint positions compared
with the refined keypoints (``bvh_max_mm``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from omegaconf import OmegaConf

from osdbench.plumbing import outputs

METRICS = ("mpjpe", "mpjpe_g", "mpjpe_pa", "accel", "gd", "skating")


def bvh_max_mm(path: Path, keypoints: np.ndarray) -> float:
    """Largest distance (mm) between the BVH's joints as bvhio reads them and our keypoints (every 10th frame)."""
    import bvhio

    from osdbench.core.skeleton import KEYPOINT_NAMES
    from osdbench.jobs.refine import TO_BVH

    root = bvhio.readAsHierarchy(str(path))
    joints = {j[0].Name: j[0] for j in root.layout()}
    named = [k for k, n in enumerate(KEYPOINT_NAMES) if n in joints]
    want = keypoints @ TO_BVH.T * 100.0
    worst = 0.0
    for f in range(0, len(keypoints), 10):
        root.loadPose(f)
        got = np.array([np.asarray(joints[KEYPOINT_NAMES[k]].PositionWorld, dtype=float) for k in named])
        worst = max(worst, float(np.abs(got - want[f, named]).max()))
    return worst * 10.0  # cm -> mm


def score(pred: np.ndarray, gt: np.ndarray, contacts: np.ndarray) -> dict[str, float]:
    """The benchmark's metrics over frames 1 ... T-1 of one clip (pred, gt (T, 26, 3), contacts (T, 2))."""
    from osdbench.core.metrics import compute_metrics

    t = lambda a: torch.from_numpy(np.asarray(a, dtype=np.float32))[None, 1:]  # noqa: E731
    m = compute_metrics(t(pred), t(gt), t(contacts), METRICS)
    return {k: float(v.mean()) for k, v in m.items()}


def roundtrip(run_dir: Path, clips: list[str] | None) -> pd.DataFrame:
    from osdbench.data.cmu import cmu
    from osdbench.jobs.refine import GROUND_MODES, refine
    from osdbench.plumbing.config import compose
    from osdbench.simulators.kinematics import ForwardKinematics

    cfg = OmegaConf.load(run_dir / "config.yaml")
    split = {}
    if cfg.dataset.name == "cmu":  # the run's own split (a run from before subject splits named test_clips or all)
        split = {k: cfg.dataset[k] for k in ("seed", "test_subjects", "val_subjects", "test_clips") if k in cfg.dataset}
        split["test_clips"] = None if split.get("test_clips") == "all" else split.get("test_clips")
    ds = OmegaConf.merge(compose(["dataset=cmu"]), {"dataset": split, "observation": cfg.observation})
    seqs = {s.meta["name"]: s for s in cmu(ds) if s.meta["split"] == "test"}
    clips = clips or list(seqs)
    missing = [c for c in clips if c not in seqs]
    if missing:
        raise SystemExit(f"--clips: {', '.join(missing)} not among this run's test clips ({', '.join(seqs)})")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in clips:
            s = seqs[name]
            src = Path(tmp) / f"{name}.npz"
            np.savez(src, q=s.observation)
            for ground in GROUND_MODES:
                res = refine(run_dir, src, Path(tmp) / f"{name}-{ground}", fps=s.fps, ground=ground)
                out = np.load(res["npz"])
                if ground == GROUND_MODES[0]:  # the input (the grounded observation refine read) once
                    kp_in = ForwardKinematics()(torch.from_numpy(out["observation"]).float()).detach().numpy()
                    rows.append({"clip": name, "frames": len(kp_in), "what": "input",
                                 **score(kp_in, s.keypoints, s.contacts)})
                rows.append({"clip": name, "frames": len(out["keypoints"]), "what": f"refined (--ground {ground})",
                             **score(out["keypoints"], s.keypoints, s.contacts),
                             "height_shift_mm": 1000 * res["height_shift_m"],
                             "bvh_max_mm": bvh_max_mm(res["bvh"], out["keypoints"])})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("--clips", nargs="*", default=None, help="CMU clip names (default: the run's test clips)")
    p.add_argument("--out", default="reports/refine_roundtrip")
    a = p.parse_args(argv)
    run_dir = Path(a.run_dir)
    df = roundtrip(run_dir, a.clips)
    base = Path(a.out)
    outputs.write_table(df, base.with_suffix(".csv"), index=False, float_format="%.4g")
    from osdbench.training.runner import git_commit

    cfg = OmegaConf.load(run_dir / "config.yaml")
    head = ["# `osdbench refine` round trip on CMU clips", "",
            f"Run `{run_dir}` ({cfg.filter.name} + {cfg.dynamics.name}, trained on `{cfg.dataset.name}`"
            + (f", test clips {list(cfg.dataset.test_clips)}"
               if cfg.dataset.get("test_clips", "all") not in ("all", None) else "")
            + f"). Generated by `python tools/refine_roundtrip.py` at code `{git_commit()}`: each clip's "
            "ground truth through the run's observation model, saved as states, refined by `osdbench refine`, "
            "scored over the whole clip "
            "(frame 0 excluded). mm; skating in %.", "", ""]
    cols = ["clip", "frames", "what", *METRICS, "height_shift_mm", "bvh_max_mm"]
    table = outputs.markdown_table(df[[c for c in cols if c in df]])
    outputs.write_text(base.with_suffix(".md"), "\n".join(head) + table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
