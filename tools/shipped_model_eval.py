"""A refiner on estimators it was not trained with: held-out CMU clips through several observation models,
each refined by ``osdbench refine`` exactly as a user runs it, scored against the clip's ground truth.

    python tools/shipped_model_eval.py [--model default|RUN_DIR ...] [--noise clean per_frame ...]
                                       [--clips N] [--split test|val] [--passes 1 2] [--draws N]
                                       [--out reports/shipped_model]
    python tools/shipped_model_eval.py --sample 06_01 per_frame tests/data/cmu_06_01_h36m17.npz

For every clip of the ``--split`` subjects of ``dataset=cmu`` (test by default; none of them trained any row;
choose between candidate models on ``val``) and every observation model:

* ``clean``: the ground-truth joints, no noise (the round trip through IK, loop and outputs, bones kept);
* ``per_frame``, ``temporal``, ``occlusion``: joint-space estimator errors (``osdbench/data/joint_noise.py``),
  written as Human3.6M-17 joints (``joints3d``, metres) -- what a user's estimator writes;
* ``trace_like``: the benchmark's own (calibrated, angle-space) observation, written as states (T, 67): the
  family a row is trained on, for reference.

Each input is refined by every ``--model``, with each of ``--passes`` (refine's: 2, its default, runs the row
forward and backward and meets the two halfway; 1 the forward pass alone); the input row is what refine read
(its IK fit, grounded), scored the same way. Metrics over frames 1 ... T-1 of each clip (the benchmark's),
frame-weighted over clips.
``--draws N``: N independent draws of each noise per clip; ``<out>_paired.csv`` gives each model's difference to
the input, paired on the same clip and draw, with its standard error (:func:`against_input`).
Writes ``<out>.csv`` (per clip and draw), ``<out>_summary.csv``, ``<out>_paired.csv`` and ``<out>.md``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf
from refine_roundtrip import METRICS, score  # noqa: E402 - the round trip's scoring (tools/ is on the path)

from osdbench.plumbing import outputs

NOISE = ("clean", "per_frame", "temporal", "occlusion", "trace_like")
PLAUSIBILITY = ("stance_slide_mm", "stance_float_mm", "penetration_mm", "jitter_mm")


def test_clips(n: int | None, split: str = "test"):
    """The ground truth of the cmu ``split`` subjects' clips (``Sequence``: q, keypoints on the subject's bones):
    ``test`` for the figures a model card reports, ``val`` for choosing between candidate models."""
    from osdbench.data.cmu import _splits, asset_path, load_asset
    from osdbench.plumbing.config import compose

    cfg = compose(["dataset=cmu", f"dataset.evaluate_on={split}"])  # the chosen subjects are "test" to the loaders
    seqs = load_asset(asset_path())
    clips = [s for s, s_split in zip(seqs, _splits(seqs, cfg.dataset)) if s_split == "test"]
    return clips[:n] if n else clips, cfg


def h36m17_of(keypoints: np.ndarray) -> np.ndarray:
    """(T, 17, 3) Human3.6M-17 joints at our keypoints (every one of the 17 has one: ``OURS_FOR_H36M``)."""
    from osdbench.data.conventions import H36M17

    return H36M17.from_keypoints(keypoints)


def limbs_h36m17() -> dict[str, list[int]]:
    from osdbench.data.conventions import H36M17_NAMES

    i = {n: k for k, n in enumerate(H36M17_NAMES)}
    return {f"{side}_{part}": [i[f"{side_name}{j}"] for j in joints]
            for side, side_name in (("l", "Left"), ("r", "Right"))
            for part, joints in (("leg", ("UpLeg", "Leg", "Foot")), ("arm", ("Arm", "ForeArm", "Hand")))}


def write_input(path: Path, clip, noise: str, rng: np.random.Generator, ocfg: dict, scale: float = 1.0) -> Path:
    from osdbench.data import joint_noise, observation

    if noise == "trace_like":
        q_hat, _ = observation.observe(clip.q, rng, clip.fps, ocfg, keypoints=clip.keypoints)
        np.savez(path, q=q_hat)
    else:
        joints = joint_noise.noisy_joints(h36m17_of(clip.keypoints), noise, rng, clip.fps, limbs_h36m17(), scale)
        np.savez(path, joints3d=joints)
    return path


def begin_report(df: pd.DataFrame, out: str, tool: str, argv, title: str, started: float) -> tuple[Path, str]:
    """Write ``df`` as ``<out>.csv`` and return (``<out>.md``'s path, the report's first lines: ``title``, the
    command ``tool`` ran with ``argv`` (None: this process's), the code version, the seconds since ``started``
    and the CPU), for the measuring tools that share these clips."""
    import shlex

    from osdbench.jobs.bench.timing import machine
    from osdbench.training.runner import code_version

    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(path.with_suffix(".csv"), index=False, float_format="%.4g")
    command = shlex.join(["python", f"tools/{tool}", *(argv if argv is not None else sys.argv[1:])])
    head = (f"# {title} (measured)\n\n`{command}` at code `{code_version()}`, {time.time() - started:.0f} s "
            f"({machine('cpu')['cpu']}): ")
    return path.with_suffix(".md"), head


def noise_rng(c: int, noise: str, draw: int = 0) -> np.random.Generator:
    """The generator of clip ``c``'s ``draw``-th draw of ``noise`` (draw 0: the draw every report before
    ``--draws`` made)."""
    key = [c, NOISE.index(noise)]
    return np.random.default_rng(key if draw == 0 else [*key, draw])


def loop_input(clip, c: int, noise: str, ocfg: dict, tmp: Path, plausibility, scale: float = 1.0):
    """Held-out clip ``c`` through ``noise`` (draw 0 of :func:`evaluate`), fitted by refine's IK and put
    where refine starts its loop: (q (1, T, 67) with its root at the origin in x, y at frame 0, the horizontal
    shift (1, 1, 2) taken off, the fitted bone log scales (1, 26) or None)."""
    import torch

    from osdbench.jobs.refine import fit_input

    src = write_input(Path(tmp) / f"{c}.npz", clip, noise, noise_rng(c, noise), ocfg, scale)
    fitted = fit_input(src, clip.fps, clip.fps, plausibility)
    subject = None if fitted.log_scale is None else torch.as_tensor(fitted.log_scale).float()[None]
    q = torch.from_numpy(fitted.q).float()[None]
    shift = q[:, :1, :2].clone()
    q[..., :2] -= shift
    return q, shift, subject


#: the smoother a practitioner would reach for instead: a temporal Gaussian of this sigma (frames) on the
#: input's keypoints (scipy.ndimage.gaussian_filter1d), scored as a row of its own
GAUSSIAN_SIGMA = 1.0


def scored(pred: np.ndarray, gt: np.ndarray, contacts: np.ndarray) -> dict[str, float]:
    """:func:`refine_roundtrip.score` and the plausibility measures (``osdbench.core.plausibility``) on the
    ground truth's own stance: the planted feet's slide and float, penetration, jitter (mm)."""
    from osdbench.core import plausibility as pl

    return {**score(pred, gt, contacts), "stance_slide_mm": pl.stance_slide(pred, contacts),
            "stance_float_mm": pl.stance_float(pred, contacts), "penetration_mm": pl.penetration(pred),
            "jitter_mm": pl.jitter(pred)}


def evaluate(models: list[str], noises: list[str], n_clips: int | None, scale: float = 1.0,
             split: str = "test", passes: tuple[int, ...] = (2,), draws: int = 1,
             feet: tuple[str, ...] = ("planted",)) -> pd.DataFrame:
    """One row per (clip, noise, draw, model): the input's scores once and a temporal Gaussian's
    (:data:`GAUSSIAN_SIGMA`), then each model's, refined with each of ``passes`` (refine's ``--passes``) and
    ``feet`` (refine's ``--feet``; with more than one of either, the model column says which: ``M (1 pass,
    feet loop)``); ``draws`` independent draws of each noise per clip (:func:`noise_rng`)."""
    from scipy.ndimage import gaussian_filter1d
    from tqdm.auto import tqdm

    from osdbench.core.state import Plausibility
    from osdbench.jobs.refine import fit_input, refine
    from osdbench.plumbing.config import root_section

    plausibility = Plausibility.from_config(root_section("plausibility"))
    clips, cfg = test_clips(n_clips, split)
    ocfg = OmegaConf.to_container(cfg.observation, resolve=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(c, n, d) for n in noises for c in range(len(clips)) for d in range(draws)]
        for c, noise, d in tqdm(jobs, desc="clips", unit="clip"):
            clip = clips[c]
            src = write_input(Path(tmp) / f"{c}-{noise}.npz", clip, noise, noise_rng(c, noise, d), ocfg, scale)
            t0 = time.perf_counter()
            fitted = fit_input(src, clip.fps, clip.fps, plausibility)  # once for every model (the rows run at 25 Hz)
            fit_s = time.perf_counter() - t0
            runs = [(model, n, f) for model in models for n in passes for f in feet]
            for m, (model, n, f) in enumerate(runs):
                t0 = time.perf_counter()
                res = refine(model, src, Path(tmp) / f"{c}-{noise}-{m}", fps=clip.fps, fitted=fitted, passes=n,
                             feet=f)
                if res["fps"] != clip.fps:
                    raise SystemExit(f"{model}: runs at {res['fps']:g} Hz; this tool fits inputs at the clips' "
                                     f"{clip.fps:g} Hz")
                out = np.load(res["npz"])
                base = {"clip": clip.meta["name"], "kind": clip.meta.get("action", ""), "noise": noise, "draw": d,
                        "scale": scale, "frames": len(out["keypoints"])}
                if m == 0:
                    rows.append({**base, "model": "input", **scored(out["input_keypoints"], clip.keypoints,
                                                                     clip.contacts)})
                    smooth = gaussian_filter1d(out["input_keypoints"], GAUSSIAN_SIGMA, axis=0, mode="nearest")
                    rows.append({**base, "model": f"gaussian (sigma {GAUSSIAN_SIGMA:g} frame)",
                                 **scored(smooth, clip.keypoints, clip.contacts)})
                which = [f"{n} pass{'es' if n > 1 else ''}"] * (len(passes) > 1) + [f"feet {f}"] * (len(feet) > 1)
                label = model if not which else f"{model} ({', '.join(which)})"
                rows.append({**base, "model": label, "fit_s": fit_s, "loop_s": time.perf_counter() - t0,
                             **scored(out["keypoints"], clip.keypoints, clip.contacts)})
    return pd.DataFrame(rows)


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Frame-weighted means per (noise, model), the input first."""
    w = df["frames"] - 1

    def agg(g):
        ww = w.loc[g.index]
        return pd.Series({k: float(np.average(g[k], weights=ww)) for k in columns} | {"clips": len(g)})

    columns = [k for k in (*METRICS, *PLAUSIBILITY) if k in df]
    out = df.groupby(["noise", "model"], sort=False)[columns].apply(agg).reset_index()
    return out


def against_input(df: pd.DataFrame, metrics: tuple[str, ...] = ("mpjpe", "mpjpe_g")) -> pd.DataFrame:
    """Per (noise, model): each metric's output minus the input's, paired on the same (clip, draw), its
    frame-weighted mean (the summary's difference) and that mean's standard error over the (clip, draw) units,
    ``sqrt(sum w^2 (d - mean)^2) / sum w``: whether a model is below its input by more than the draws' scatter."""
    keys = ["noise", "clip", "draw"]
    base = df[df["model"] == "input"].set_index(keys)
    rows = []
    for (noise, model), g in df[df["model"] != "input"].groupby(["noise", "model"], sort=False):
        g = g.set_index(keys)
        w = (g["frames"] - 1).to_numpy(float)
        row = {"noise": noise, "model": model, "units": len(g)}
        for k in metrics:
            d = (g[k] - base.loc[g.index, k]).to_numpy(float)
            mean = float(np.average(d, weights=w))
            row[f"{k} - input"] = mean
            row[f"{k} se"] = float(np.sqrt(np.sum(w ** 2 * (d - mean) ** 2)) / w.sum())
        rows.append(row)
    return pd.DataFrame(rows)


def write_sample(clip_name: str, noise: str, path: Path) -> None:
    """A held-out clip through ``noise`` as Human3.6M-17 joints (``joints3d``, float32, metres, z up, 25 Hz),
    and its ground truth beside it (``<stem>_truth.npz``: ``keypoints`` (T, 26, 3), for ``osdbench view
    --truth``)."""
    clips, _cfg = test_clips(None)
    names = [c.meta["name"] for c in clips]
    if clip_name not in names:
        raise SystemExit(f"--sample: {clip_name} is not a test clip ({', '.join(names)})")
    c = names.index(clip_name)
    clip = clips[c]
    rng = noise_rng(c, noise)
    from osdbench.data import joint_noise

    joints = joint_noise.noisy_joints(h36m17_of(clip.keypoints), noise, rng, clip.fps, limbs_h36m17())
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, joints3d=joints.astype(np.float32))
    np.savez_compressed(path.with_name(path.stem + "_truth.npz"), keypoints=clip.keypoints.astype(np.float32))
    print(f"wrote {path} ({len(joints)} frames at {clip.fps:g} Hz, {noise}) and its ground truth")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sample", nargs=3, metavar=("CLIP", "NOISE", "PATH"), default=None,
                   help="only write one clip's noisy joints and its ground truth (the README's example input)")
    p.add_argument("--model", nargs="+", default=["default"], help="models or run folders (default: default)")
    p.add_argument("--noise", nargs="+", default=list(NOISE), choices=NOISE)
    p.add_argument("--clips", type=int, default=None, help="only the first N clips")
    p.add_argument("--split", choices=("test", "val"), default="test",
                   help="the cmu subjects to refine: test (the card's figures) or val (to choose a model)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="multiply the joint-space models' error (the same draws; clean and trace_like unchanged)")
    p.add_argument("--passes", nargs="+", type=int, default=[2], choices=[1, 2],
                   help="refine's --passes to score each model with (default 2, refine's default; 1 2: both)")
    p.add_argument("--feet", nargs="+", default=["planted"], choices=["planted", "loop"],
                   help="refine's --feet to score each model with (default planted, refine's default)")
    p.add_argument("--draws", type=int, default=1,
                   help="independent draws of each noise per clip (default 1); the differences to the input get "
                        "standard errors over the (clip, draw) pairs")
    p.add_argument("--out", default="reports/shipped_model")
    a = p.parse_args(argv)
    if a.sample:
        write_sample(a.sample[0], a.sample[1], Path(a.sample[2]))
        return 0
    from osdbench.plumbing.versions import git_commit

    started, commit = time.perf_counter(), git_commit()  # the code that ran, read before it runs
    df = evaluate(a.model, a.noise, a.clips, a.scale, a.split, tuple(a.passes), a.draws, tuple(a.feet))
    base = Path(a.out)
    named = lambda ext: base.parent / f"{base.name}{ext}"  # noqa: E731 - not with_suffix: a stem may hold a dot
    outputs.write_table(df, named(".csv"), index=False, float_format="%.4g")
    summ = summary(df)
    outputs.write_table(summ, named("_summary.csv"), index=False, float_format="%.4g")
    head = ["# Refining estimators the model was not trained with (held-out CMU clips)", "",
            f"Generated by `python tools/shipped_model_eval.py --model {' '.join(a.model)} --noise {' '.join(a.noise)} "
            f"{'' if a.clips is None else f'--clips {a.clips} '}--scale {a.scale:g} "
            f"--split {a.split} --passes {' '.join(map(str, a.passes))} --feet {' '.join(a.feet)} "
            f"--draws {a.draws}` at "
            f"code `{commit}` in {time.perf_counter() - started:.0f} s: the {df['clip'].nunique()} clips of the "
            f"cmu {a.split} subjects, each through the observation models below ({a.draws} draw"
            f"{'s' if a.draws > 1 else ''} each), refined by `osdbench refine`; `input` "
            "is what refine read (its IK fit, grounded), `gaussian` that input smoothed over frames. Frames 1 ... T-1, "
            "frame-weighted; mm, skating in %; stance slide (mm/frame) and stance float on the truth's stance, "
            "penetration and jitter (mm/frame^2) as `osdbench/core/plausibility.py` defines them. "
            "Observation models: `osdbench/data/joint_noise.py` (joint space, never trained on) and `trace_like` "
            "(the benchmark's, the family the rows train on).", "", ""]
    table = outputs.markdown_table(summ)
    paired = against_input(df)
    outputs.write_table(paired, named("_paired.csv"), index=False, float_format="%.4g")
    table += ("\n\n## Against the input, paired\n\nEach model's metric minus the input's on the same clip and draw: "
              "the frame-weighted mean and its standard error over the (clip, draw) pairs (mm; below 0: lower than "
              "the input).\n\n" + outputs.markdown_table(paired.round(3)))
    outputs.write_text(named(".md"), "\n".join(head) + table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
