"""Does the physics predict the body better than kinematics would? A fusing row's one-step prediction
q_{t+1|t} (eq. 4: the PD-and-contact simulation's velocity carried over the frame) scored against the truth,
beside constant-velocity extrapolations that have no physics in them.

    python tools/prediction_error.py [--model default|RUN_DIR ...] [--noise clean per_frame occlusion]
                                     [--split val|test] [--out reports/prediction_error]

Held-out CMU clips through the observation models of ``tools/shipped_model_eval.py`` (the same draws), fitted
by refine's IK and rolled forward once (the loop as it runs online). Per model and observation model, MPJPE and
MPJPE-G (the benchmark's; mm; frames 2 ... T-1, frame-weighted) of:

* ``input``: the observation the row reads, and ``output``: the row's filtered state q_{t|t};
* ``prediction``: the row's q_{t+1|t}, before the gain corrects it;
* ``cv(output)``: q_{t|t} + (q_{t|t} - q_{t-1|t-1}), the row's own last two estimates carried on at constant
  velocity (what the prediction would be with no physics at all);
* ``cv(truth)``: the same extrapolation of the ground truth itself: what the motion's own change of velocity over
  a frame costs any predictor that does not know it (no noise in it; the same for every model and noise).

``prediction`` close to ``cv(output)``: the physics adds nothing to the prediction that the last velocity does
not; the gain can then only trade the observation's noise against ``cv``'s error, which at 25 Hz is
``cv(truth)`` and more. Writes ``<out>.csv`` and ``<out>.md``; names the CPU.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from omegaconf import OmegaConf
from refine_roundtrip import score  # noqa: E402 - tools/ is on the path
from shipped_model_eval import NOISE, begin_report, loop_input, test_clips  # noqa: E402

ROWS = ("input", "output", "prediction", "cv(output)", "cv(truth)")


def constant_velocity(q: torch.Tensor) -> torch.Tensor:
    """(B, T, 67) states -> (B, T, 67) whose frame t >= 2 is frame t-1 carried on by its velocity from t-2 to
    t-1 over one frame (the root rotation on the manifold); frames 0 and 1 copied."""
    from osdbench.core import state

    out = q.clone()
    out[:, 2:] = state.integrate(q[:, 1:-1], state.difference(q[:, 1:-1], q[:, :-2]), 1.0)
    return out


def constant_velocity_keypoints(kp: np.ndarray) -> np.ndarray:
    """(T, 26, 3) keypoints -> frame t >= 2 as 2 kp[t-1] - kp[t-2] (frames 0, 1 copied): the extrapolation in
    keypoint space, where the truth lives on its subject's own bones."""
    out = kp.copy()
    out[2:] = 2 * kp[1:-1] - kp[:-2]
    return out


def rows(models: list[str], noises: list[str], split: str) -> list[dict]:
    from osdbench.core.state import Plausibility
    from osdbench.jobs.refine import load_row
    from osdbench.plumbing.config import root_section

    plausibility = Plausibility.from_config(root_section("plausibility"))
    clips, cfg = test_clips(None, split)
    ocfg = OmegaConf.to_container(cfg.observation, resolve=True)
    systems = {m: load_row(m)[0] for m in models}
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for noise in noises:
            scores = {(m, r): [] for m in systems for r in ROWS}
            for c, clip in enumerate(clips):
                q, shift, subject = loop_input(clip, c, noise, ocfg, tmp, plausibility)
                truth_cv = constant_velocity_keypoints(clip.keypoints)  # on the truth's own bones
                for m, system in systems.items():
                    if not (system.dynamics.simulates and system.filter.fuses):
                        raise SystemExit(f"{m}: not a fusing row with a simulation; it has no prediction to score")
                    with torch.inference_mode():
                        res = system.rollout(q, None, subject)
                        states = {"input": q, "output": res["q"], "prediction": res["q_pred"],
                                  "cv(output)": constant_velocity(res["q"])}
                        kps = {r: system.keypoints(x, subject)[0].numpy() for r, x in states.items()}
                    for kp in kps.values():  # back where refine's output puts it (MPJPE-G is not aligned)
                        kp[..., :2] += shift[0].numpy()
                    for r, kp in {**kps, "cv(truth)": truth_cv}.items():
                        s = score(kp[1:], clip.keypoints[1:], clip.contacts[1:])  # frames 2 ... T-1
                        scores[(m, r)].append((len(kp) - 2, s["mpjpe"], s["mpjpe_g"]))
            for (m, r), recs in scores.items():
                a = np.array(recs)
                out.append({"model": m, "noise": noise, "row": r, "clips": len(a),
                            "mpjpe": float(np.average(a[:, 1], weights=a[:, 0])),
                            "mpjpe_g": float(np.average(a[:, 2], weights=a[:, 0]))})
                print(out[-1], flush=True)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", nargs="+", default=["default"])
    p.add_argument("--noise", nargs="+", default=["clean", "per_frame", "occlusion"], choices=NOISE)
    p.add_argument("--split", choices=("val", "test"), default="val")
    p.add_argument("--out", default="reports/prediction_error")
    a = p.parse_args(argv)
    from osdbench.plumbing.outputs import markdown_table

    t0 = time.time()
    df = pd.DataFrame(rows(a.model, a.noise, a.split))
    md, head = begin_report(df, a.out, "prediction_error.py", argv, "Does the physics predict better than "
                            "kinematics?", t0)
    wide = df.pivot_table(index=["model", "noise"], columns="row", values="mpjpe", sort=False)[list(ROWS)]
    text = (head + f"the cmu {a.split} subjects' "
            "clips through each observation model (as `tools/shipped_model_eval.py` draws them), fitted by "
            "refine's IK, rolled forward once. MPJPE (mm, frames 2 ... T-1, frame-weighted) of the input, the "
            "row's filtered output, its one-step prediction q_{t+1|t}, and constant-velocity extrapolations of "
            "its output and of the truth (`tools/prediction_error.py`'s docstring).\n\n"
            + markdown_table(wide.round(2).reset_index()) + "\n\nMPJPE-G beside MPJPE, every row: `"
            + Path(a.out).with_suffix(".csv").name + "`.\n")
    md.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
