"""Does a fusing row's learned gain follow its input? The row rolled over held-out CMU clips through several
observation models (as ``tools/shipped_model_eval.py`` writes and fits them), its Kalman gain's diagonal read
at every frame.

    python tools/gain_response.py [--model default|RUN_DIR ...] [--noise clean per_frame trace_like]
                                  [--variant learned K=1,CH=I ...] [--split val|test] [--passes 1|2]
                                  [--out reports/gain_response]

Per model and observation model: the input's and the output's MPJPE and MPJPE-G (the benchmark's, frames
1 ... T-1, frame-weighted, as ``shipped_model_eval`` scores; both on the row's own skeleton, so the input's
differs a little from row to row), the
mean of K's diagonal over the 60 joint angles and over the root's 7 values, and
``K spread``, the std over frames of each joint-angle entry, averaged (0: a constant gain). A gain that
weighs its input by how good it is would be near 1 on clean input and lower on a noisy one.
``--probe``: the leave-one-clip-out R^2 with which the gain's GRU state (and K's diagonal) predicts the input's
error (:func:`probe`). ``--variant``: the row patched (:func:`apply_variant`: K = k I, C = H = I, no low-pass,
another update form) -- what keeps the output from the input when the gain lets it all through.
Writes ``<out>.csv`` and ``<out>.md``; names the CPU.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np
import pandas as pd
import torch
from omegaconf import OmegaConf
from refine_roundtrip import score  # noqa: E402 - tools/ is on the path
from shipped_model_eval import NOISE, begin_report, loop_input, test_clips  # noqa: E402


def _wrap_gain(system, after) -> None:
    """Route every step's learned gain through ``after(K (B, 67, 67), h (B, G)) -> (K, h)``; the physics, the GRU
    and its inputs unchanged."""
    gain = system.filter.gain

    def wrapped(*args, **kw):
        return after(*gain(*args, **kw))
    system.filter.gain = wrapped


def _zero_w_column(k: torch.Tensor) -> torch.Tensor:
    """K's column at the root quaternion's w slot set to 0: in the product form that column meets the
    innovation's w (about 1), so it adds a learned vector to the state at every frame."""
    from osdbench.core import state

    k = k.clone()
    k[..., state.ROOT_QUAT_W] = 0.0
    return k


def apply_variant(system, variant: str) -> None:
    """Patch a loaded row by ``variant``, comma-separated parts (``learned``: as trained):

    * ``K=k``: K = k I in the learned gain's place;
    * ``CH=I``: the learned observation / adaptation matrices C, H of eq. 3 set to I;
    * ``alpha=1``: no complementary low-pass on the observed joint angles;
    * ``update=<form>``: the update in another innovation form (``osdbench.method.loop_rules.INNOVATIONS``);
    * ``Kw=0``: the learned K's w column zeroed (:func:`_zero_w_column`).

    ``K=1,CH=I,alpha=1,update=linear`` (or ``geodesic``) makes the output the input exactly; dropping one part at a
    time says what each costs."""
    from osdbench.method.loop_rules import INNOVATIONS

    for part in filter(None, variant.split(",")):
        key, _, value = part.partition("=")
        if part == "learned":
            continue
        if part == "Kw=0":
            _wrap_gain(system, lambda k, h: (_zero_w_column(k), h))
        elif key == "K":
            _wrap_gain(system, lambda k, h, c=float(value): (c * torch.eye(k.shape[-1], dtype=k.dtype).expand_as(k), h))
        elif part == "CH=I":
            with torch.no_grad():
                system.C.copy_(torch.eye(system.C.shape[0]))
                system.H.copy_(torch.eye(system.H.shape[0]))
        elif part == "alpha=1":
            if system.comp_alpha is not None:  # (a row without the low-pass has nothing to set)
                with torch.no_grad():
                    system.comp_alpha.fill_(1.0)
        elif key == "update" and value in INNOVATIONS:
            system.innovation = INNOVATIONS[value]()
        else:
            raise SystemExit(f"--variant {variant}: unknown part {part!r}; use learned, K=<k>, Kw=0, CH=I, alpha=1 or "
                             f"update=<{'|'.join(INNOVATIONS)}>")


def observation_model(noise: str, ocfg: dict) -> tuple[str, dict]:
    """``--noise`` entry -> (observation model, observation config). ``trace_like@x``: the TRACE-like model with
    every randomised noise scale (``configs/observation/randomized.yaml``'s keys) times ``x`` -- one member of the
    family the shipped model is trained on, at intensity x (its training range 0.1-2.5)."""
    kind, _, intensity = noise.partition("@")
    if kind not in NOISE or (intensity and kind != "trace_like"):
        raise SystemExit(f"--noise {noise}: use one of {', '.join(NOISE)}, or trace_like@<intensity>")
    if not intensity:
        return kind, ocfg
    from osdbench.plumbing.config import compose

    keys = list(compose(["observation=randomized"]).observation.randomize["keys"])
    x = float(intensity)
    return kind, {**ocfg, "randomize": {"intensity": [x, x], "per_key": [1.0, 1.0], "definition_seed": False,
                                        "keys": keys}}


def _record_state(system, store: list) -> None:
    """Keep the gain GRU's state h (B, G) of every step in ``store`` (the probe's input)."""
    def keep(k, h):
        store.append(h.detach()[0].numpy().copy())
        return k, h
    _wrap_gain(system, keep)


def ridge_r2(x: np.ndarray, y: np.ndarray, groups: np.ndarray, lam: float = 10.0) -> float:
    """R^2 of a ridge regression of y (N,) on x (N, D), standardised on the training part, each group (a clip)
    predicted by a fit on the others (leave one clip out): how much of y x makes known on a clip it never saw."""
    pred = np.empty_like(y)
    for g in np.unique(groups):
        tr, te = groups != g, groups == g
        mu, sd = x[tr].mean(0), x[tr].std(0) + 1e-8
        a = np.c_[(x[tr] - mu) / sd, np.ones(tr.sum())]
        w = np.linalg.solve(a.T @ a + lam * np.eye(a.shape[1]), a.T @ y[tr])
        pred[te] = np.c_[(x[te] - mu) / sd, np.ones(te.sum())] @ w
    return float(1 - ((y - pred) ** 2).sum() / ((y - y.mean()) ** 2).sum())


def probe(records: list[tuple]) -> dict:
    """records: (clip, input MPJPE, h (T-1, G), K diag mean over the joint angles (T-1,)) per clip and noise ->
    the leave-one-clip-out R^2 of log input MPJPE (per frame, the clip's) from h and from K's diagonal."""
    groups = np.concatenate([np.full(len(h), c) for c, _, h, _ in records])
    y = np.concatenate([np.full(len(h), np.log(e)) for _, e, h, _ in records])
    h = np.concatenate([h for *_, h, _ in records])
    k = np.concatenate([k for *_, k in records])[:, None]
    return {"R2 from GRU state": ridge_r2(h, y, groups), "R2 from K diag": ridge_r2(k, y, groups)}


def rows(models: list[str], noises: list[str], split: str, variants: list[str], probed: list | None = None,
         passes: int = 1) -> list[dict]:
    """The table's rows; with ``probed`` (a list), what each learned row's GRU state knows of the input's error
    (:func:`probe`) is appended to it, one dict per model."""
    from osdbench.core import state
    from osdbench.core.state import Plausibility
    from osdbench.jobs.refine import load_row
    from osdbench.method import two_pass
    from osdbench.plumbing.config import root_section

    plausibility = Plausibility.from_config(root_section("plausibility"))
    clips, cfg = test_clips(None, split)
    ocfg = OmegaConf.to_container(cfg.observation, resolve=True)
    systems = {}
    for m in models:
        for v in variants:
            system = load_row(m)[0]
            apply_variant(system, v)
            systems[m if v == "learned" else f"{m} {v}"] = system
    states = {m: [] for m in models if probed is not None}
    for m in states:
        _record_state(systems[m], states[m])
    records = {m: [] for m in states}
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for noise in noises:
            acc = {m: [] for m in systems}
            kind, cfg_noise = observation_model(noise, ocfg)
            for c, clip in enumerate(clips):
                q, shift, subject = loop_input(clip, c, kind, cfg_noise, tmp, plausibility)
                for m, system in systems.items():
                    if m in states:
                        states[m].clear()
                    with torch.inference_mode():
                        res = system.rollout(q, None, subject)  # (the gain read from the forward pass)
                        q_out = res["q"] if passes == 1 else two_pass.met_with_backward(system, res["q"], q, None,
                                                                                        subject)
                        kp_in, kp_out = (system.keypoints(x, subject)[0].numpy() for x in (q, q_out))
                    for kp in (kp_in, kp_out):  # back where refine's output puts it (MPJPE-G is not aligned)
                        kp[..., :2] += shift[0].numpy()
                    s_in, s_out = (score(k, clip.keypoints, clip.contacts) for k in (kp_in, kp_out))
                    e_in, e_out = s_in["mpjpe"], s_out["mpjpe"]
                    if res.get("k_diag") is None:
                        raise SystemExit(f"{m}: its filter does not fuse; this tool reads a fusing row's gain")
                    k = res["k_diag"][0, 1:]
                    joints = k[:, state.JOINT_ANGLES]
                    root = torch.cat([k[:, state.ROOT_POS], k[:, state.ROOT_QUAT_XYZ], k[:, state.ROOT_QUAT_W]], -1)
                    acc[m].append((e_in, e_out, joints.mean(-1).numpy(), float(root.mean()),
                                   float(joints.std(0).mean()), s_in["mpjpe_g"], s_out["mpjpe_g"]))
                    if m in states:
                        records[m].append((c, e_in, np.stack(states[m]), joints.mean(-1).numpy()))
            for m, recs in acc.items():
                w = np.array([len(r[2]) for r in recs], dtype=float)  # frames 1 ... T-1 of each clip
                mean = lambda i: float(np.average([r[i] for r in recs], weights=w))  # noqa: E731
                out.append({"model": m, "noise": noise, "clips": len(recs), "input mpjpe": mean(0),
                            "output mpjpe": mean(1), "input mpjpe_g": mean(5), "output mpjpe_g": mean(6),
                            "K joints": float(np.concatenate([r[2] for r in recs]).mean()),
                            "K root": mean(3), "K spread": mean(4)})
                print(out[-1], flush=True)
    for m, recs in records.items():
        probed.append({"model": m, "noises": " ".join(noises), **probe(recs)})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", nargs="+", default=["default"])
    p.add_argument("--noise", nargs="+", default=["clean", "per_frame", "trace_like"],
                   help=f"of {', '.join(NOISE)}, or trace_like@<intensity> (observation_model)")
    p.add_argument("--split", choices=("val", "test"), default="val")
    p.add_argument("--variant", nargs="+", default=["learned"],
                   help="learned (as trained) or parts such as K=1,CH=I,alpha=1,update=geodesic (apply_variant)")
    p.add_argument("--probe", action="store_true",
                   help="also: how well the gain's GRU state predicts the input's error on clips it never saw")
    p.add_argument("--passes", type=int, choices=(1, 2), default=1,
                   help="the output of 1 pass (the loop as it runs online) or 2 (forward and backward, met halfway: "
                        "refine's default); K is read from the forward pass either way")
    p.add_argument("--out", default="reports/gain_response")
    a = p.parse_args(argv)
    from osdbench.plumbing.outputs import markdown_table

    t0 = time.time()
    probed = [] if a.probe else None
    df = pd.DataFrame(rows(a.model, a.noise, a.split, a.variant, probed, a.passes))
    md, head = begin_report(df, a.out, "gain_response.py", argv, "Does the learned gain follow its input?", t0)
    text = (head + f"the cmu {a.split} subjects' clips, each through "
            "the observation models below (as `tools/shipped_model_eval.py` draws them), fitted by refine's IK and "
            "rolled over whole; MPJPE and MPJPE-G (the benchmark's), mm, input and output both on the row's own "
            "skeleton; K: the Kalman gain's diagonal, mean over frames (joint "
            "angles, root), and its spread (std over frames per joint-angle entry, averaged).\n\n"
            + markdown_table(df.round(3)) + "\n")
    if probed:
        text += ("\n## What the gain's GRU state knows of the input's error\n\nLeave-one-clip-out R^2 of the log of "
                 "each clip's input MPJPE (one value per frame, over every noise above) from a ridge regression on "
                 "the GRU state h at that frame (standardised, lambda 10), and from K's joint-angle diagonal alone. "
                 "R^2 near 1: the state knows how good the input is; a gain that does not follow it does not use it."
                 "\n\n" + markdown_table(pd.DataFrame(probed).round(3)) + "\n")
    md.write_text(text)
    print(f"wrote {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
