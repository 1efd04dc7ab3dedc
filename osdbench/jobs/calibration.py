"""``osdbench data calibrate``: fit the TRACE-like observation model to the paper's TRACE rows.

Two stages, both Optuna studies in one SQLite file (``runs/calibration.db``), so a killed calibration resumes:

1. **observation** (cheap, no training): the raw observation of a calibration set is scored against the
   ground truth under the benchmark's protocol (``dataset.align``, window, rate, ``model.skeleton``). The
   set: ``dataset=synthetic``, 4 subjects x the 6 families x 2 clips; ``dataset=cmu``, every
   ``dataset.calibration_every``-th clip of the training subjects, whole (a recording aligned at frame 0 has
   a smaller error in its first seconds); observation seeds separate from the benchmark's in both. The
   objective is the weighted sum of squared relative errors to the paper's TRACE row of Table 1 and of
   Table 5 (:data:`TARGETS`). The slowly varying pose error is fitted as one magnitude E, split into a
   constant part (``definition_offset`` = E s) and a random part (``pose_bias`` = E sqrt(1 - s^2)) by the
   systematic share s, which stage 1 holds fixed (the raw observation's metrics cannot tell the two apart).
2. **learned** (``--learned-trials N``, trains): the one learned target the issue allows, cKF 1/1 of
   Table 4: its MPJPE relative to the TRACE row (paper 59.9 / 78.4). A grid over s, one training each on the
   default profile (seed 0, stage 1's parameters otherwise), scored on the validation split where the
   dataset has one (cmu); the s closest to the paper's ratio wins.

Parameters not fitted are chosen and say why in :data:`CHOSEN`.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from osdbench.plumbing import outputs

#: the paper's TRACE rows, the calibration targets: Table 1 (Human3.6M) and Table 5; with the weight each
#: squared relative error gets. Table 1 weighs most: the validity targets hold the TRACE row to +-10 % of it,
#: and at equal weights the fit gave up 11-24 % of MPJPE, PA and Accel for Table 5's GD and skating (the
#: observation's foot heights and foot steps grow with its pose error); GP's value is small (1 mm = 40 %)
TARGETS = {"mpjpe": (78.1, 1.0), "mpjpe_g": (152.7, 1.0), "mpjpe_pa": (62.5, 1.0), "pck": (88.3, 1.0),
           "cps": (169.1, 1.0), "grp": (125.9, 1.0), "accel": (19.2, 1.0),
           "gp": (2.6, 0.1), "gd": (12.5, 0.3), "friction": (31.5, 0.0), "velocity": (22.4, 0.0),
           "skating": (37.0, 0.3)}
#: why a paper metric has weight 0 (reported beside the others, not fitted)
NOT_TARGETS = {"friction": "our definition is the paper text's (mean point movement); the paper's number comes "
                           "from the authors' code, which sums the ankle and foot points' movements",
               "velocity": "our definition is the paper text's (Euclidean speeds); the authors' code compares an "
                           "L2 speed with an L1 one"}
#: the one learned target: cKF 1/1's MPJPE over TRACE's in Table 4 of the paper
LEARNED_ROW = ("cKF_1/1", ["filter=classical_kf", "filter.ratio=1", "dynamics=pd_inertia_bias"], 59.9 / 78.4)
#: stage 1's search space (log-uniform where the lower bound is > 0)
RANGES = {"jitter": (0.001, 0.05), "root_jitter": (0.0005, 0.03), "depth_jitter": (0.0005, 0.08),
          "depth_drift": (0.01, 0.5), "lateral_drift": (0.005, 0.2), "pose_error": (0.01, 0.2),
          "burst_rate": (0.02, 1.0), "burst_magnitude": (0.05, 0.8), "float_height": (0.0, 0.08),
          "root_rot_noise": (0.002, 0.12), "root_flip_rate": (0.0, 0.1), "mean_pose_shrinkage": (0.0, 0.4),
          "motion_lag": (0.0, 0.15), "ground_snap": (0.0, 1.0), "depth_pose_error": (0.0, 0.4),
          "foot_snap": (0.0, 1.0)}
#: parameters set by reasoning, not fitted (the raw observation's metrics do not constrain them)
CHOSEN = {
    "depth_scale_gain": (1.0, "a monocular estimator that assumes an average body has the full scale "
                              "ambiguity: a subject of scale s appears at distance d / s"),
    "occluded_limb_share": (0.7, "self-occlusion of the limb turned away from the camera is the dominant "
                                 "failure of monocular estimators; which limb a burst hits does not change "
                                 "the raw observation's averages, so it is not fitted"),
}
LEARNED_GRID = (0.0, 0.3, 0.55, 0.8)
#: bump when calibration_clips changes what it generates or how it is scored
CALIBRATION_SET_VERSION = 4  # 4: the cmu clips carry their subjects' bone scales
#: the datasets a calibration set can be drawn from, and the words the report uses for it
CALIBRATION_SETS = {"synthetic": "4 synthetic subjects x 6 families x 2 clips (separate seeds from the benchmark)",
                    "cmu": "every dataset.calibration_every-th clip of the CMU training subjects, whole "
                           "(observation seeds separate from the benchmark's)"}


def split_pose_error(pose_error: float, share: float) -> dict[str, float]:
    """The slowly varying pose error E split by the systematic share s: constant part E s (the joint
    definitions), random part E sqrt(1 - s^2) (so the total RMS stays E)."""
    return {"definition_offset": pose_error * share, "pose_bias": pose_error * float(np.sqrt(1.0 - share**2))}


def systematic_share(ocfg) -> float:
    """The share s of a config's observation: definition_offset / sqrt(definition_offset^2 + pose_bias^2)."""
    d, b = float(ocfg.get("definition_offset", 0.0)), float(ocfg["pose_bias"])
    return d / max(np.hypot(d, b), 1e-12)


def observation_metrics(windows, names=None, skeleton: str = "subject") -> dict[str, float]:
    """Raw-observation metrics (means over windows) of a WindowDataset, on the bones the TRACE rows are scored
    with (``model.skeleton``: each window's own, or the average skeleton's)."""
    import torch

    from osdbench.core.metrics import ALL_METRICS, compute_metrics
    from osdbench.simulators.kinematics import ForwardKinematics

    t = windows.tensors
    with torch.no_grad():
        subject = t["bone_log_scale"] if skeleton == "subject" else None
        pred = ForwardKinematics()(t["observation"], subject=subject)
        m = compute_metrics(pred, t["keypoints"], t["contacts"], names or ALL_METRICS)
    return {k: float(np.nanmean(v.numpy())) for k, v in m.items()}


def objective_value(m: dict[str, float]) -> float:
    return float(sum(w * ((m[k] - v) / v) ** 2 for k, (v, w) in TARGETS.items()))


def calibration_clips(cfg):
    """The calibration set of ``cfg.dataset`` (:data:`CALIBRATION_SETS`), with observation seeds from a
    generator separate from the benchmark's: [(Sequence without observation, bone scale for the depth
    ambiguity, observation seed)]."""
    from osdbench.data.schema import Sequence

    dcfg = cfg.dataset
    rng = np.random.default_rng(int(dcfg.seed) + 999)
    clips = []
    if dcfg.name == "cmu":
        from osdbench.data.cmu import asset_path, load_asset, training_clips
        from osdbench.data.schema import overall_bone_scale

        for s in training_clips(load_asset(asset_path()), dcfg)[::int(dcfg.calibration_every)]:
            clips.append((s, overall_bone_scale(s.meta), int(rng.integers(1 << 62))))
        return clips
    from osdbench.data.synthetic import GENERATION_FPS, generate_clip, subject_scales

    for scale in subject_scales(4, float(dcfg.bone_scale_sd)):  # stratified, as the benchmark's subjects
        for fam in dcfg.families:
            for _ in range(2):
                crng = np.random.default_rng(rng.integers(1 << 62))
                q, kp, c, _ = generate_clip(fam, crng, scale, float(dcfg.clip_seconds))
                seq = Sequence(q, kp, q, c, GENERATION_FPS, {"bone_scale": float(scale)})
                clips.append((seq, float(scale), int(crng.integers(1 << 62))))
    return clips


def score_observation(cfg, clips, ocfg: dict) -> dict[str, float]:
    from osdbench.data import observation as obs_model
    from osdbench.data.datamodule import windows_for
    from osdbench.data.schema import Sequence, bone_offsets

    skeleton = obs_model.scored_skeleton(cfg)
    seqs = []
    for s, scale, seed in clips:
        q_hat, _ = obs_model.observe(s.q, np.random.default_rng(seed), s.fps, ocfg, keypoints=s.keypoints,
                                     bone_scale=scale,
                                     scored_bones=bone_offsets(s.meta) if skeleton == "subject" else None)
        seqs.append(Sequence(s.q, s.keypoints, q_hat, s.contacts, s.fps, s.meta))
    return observation_metrics(windows_for(seqs, cfg), skeleton=skeleton)


def _storage(cfg) -> str:
    Path(cfg.runs_dir).mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{Path(cfg.runs_dir).resolve() / 'calibration.db'}"


def fit_observation(cfg, trials: int, share: float, progress: bool = True):
    """Stage 1. Returns (study, best observation values (a dict of config keys), best metrics)."""
    import optuna

    base = OmegaConf.to_container(cfg.observation, resolve=True)
    base.update({k: v for k, (v, _why) in CHOSEN.items()})
    clips = calibration_clips(cfg)

    def values(params: dict) -> dict:
        p = dict(params)
        return {**base, **{k: v for k, v in p.items() if k != "pose_error"},
                **split_pose_error(p["pose_error"], share)}

    def objective(trial):
        params = {k: trial.suggest_float(k, lo, hi, log=lo > 0) for k, (lo, hi) in RANGES.items()}
        m = score_observation(cfg, clips, values(params))
        trial.set_user_attr("metrics", m)
        return objective_value(m)

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # a new objective or calibration set is a new study (old trials were scored on something else)
    from osdbench.data.observation import RULES_VERSION

    weights = hashlib.sha256(json.dumps([TARGETS, CALIBRATION_SET_VERSION, OmegaConf.to_container(
        cfg.dataset, resolve=True), str(cfg.model.skeleton), RULES_VERSION], sort_keys=True).encode()).hexdigest()[:6]
    study = optuna.create_study(study_name=f"observation-calibration-share{share:.3f}-{weights}", storage=_storage(cfg),
                                direction="minimize", sampler=optuna.samplers.TPESampler(seed=0, multivariate=True),
                                load_if_exists=True)
    if len(study.trials) == 0:  # start from the current defaults
        start = {k: float(base.get(k, 0.0)) for k in RANGES if k != "pose_error"}
        start["pose_error"] = float(np.hypot(base.get("definition_offset", 0.0), base["pose_bias"]))
        study.enqueue_trial({k: float(np.clip(v, *RANGES[k])) for k, v in start.items()})
    left = max(0, trials - len([t for t in study.trials if t.state.is_finished()]))
    if left:
        study.optimize(objective, n_trials=left, show_progress_bar=progress)
    best = study.best_trial
    return study, values(best.params), best.user_attrs["metrics"]


def observation_overrides(observation: dict) -> list[str]:
    """Command-line overrides that set an observation config's scalar values (its ranges and mappings stay the
    YAML's): strings quoted, None as ``null`` (``randomize: null``)."""
    def value(v):
        return "null" if v is None else repr(v) if isinstance(v, str) else str(v)

    return [f"observation.{k}={value(v)}" for k, v in observation.items()
            if k != "name" and not isinstance(v, (list, dict))]


def fit_learned(cfg, overrides: list[str], observation: dict, trials: int, progress: bool = True):
    """Stage 2: cKF 1/1 trained once per systematic share of :data:`LEARNED_GRID` (the first ``trials``
    points). Returns [(share, ratio, cKF MPJPE, TRACE MPJPE)] for every finished point."""
    import optuna

    from osdbench.plumbing.config import compose
    from osdbench.training import runner

    name, row_overrides, _target = LEARNED_ROW
    total = float(np.hypot(observation["definition_offset"], observation["pose_bias"]))
    grid = list(LEARNED_GRID[:max(1, trials)])

    def config_for(share: float):
        obs = {**observation, **split_pose_error(total, share)}
        obs_over = observation_overrides(obs)
        # scored on the validation split where the dataset has one (never its test split)
        split = ["dataset.evaluate_on=val"] if "evaluate_on" in cfg.dataset else []
        return compose(list(overrides) + row_overrides + obs_over + split + [
            f"name=calibration/{name.replace('/', '_')}/share{share:.2f}", "seed=0"])

    def objective(trial):
        share = trial.suggest_categorical("share", grid)
        taken = [t for t in trial.study.get_trials(deepcopy=False, states=(
            optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.COMPLETE))
            if t.number != trial.number and t.params.get("share") == share]
        if taken:  # another process (calibrations may run side by side) has this grid point
            raise optuna.TrialPruned(f"share {share} is trial {taken[0].number}'s")
        rcfg = config_for(share)
        res = runner.run(rcfg, progress=progress, print_table=False)
        from osdbench.data.datamodule import MotionDataModule

        dm = MotionDataModule(rcfg)
        dm.setup()
        trace = observation_metrics(dm.test_set, ("mpjpe",), skeleton=str(rcfg.model.skeleton))["mpjpe"]
        ckf = float(res["metrics"]["mpjpe"]["mean"])
        trial.set_user_attr("ckf_mpjpe", ckf)
        trial.set_user_attr("trace_mpjpe", trace)
        return abs(ckf / trace - LEARNED_ROW[2])

    study = optuna.create_study(study_name=f"observation-calibration-learned-{total:.5f}", storage=_storage(cfg),
                                direction="minimize", sampler=optuna.samplers.GridSampler({"share": grid}, seed=0),
                                load_if_exists=True)
    done = {t.params["share"] for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE}
    left = [s for s in grid if s not in done]
    # a point whose trial failed counts as drawn for the grid sampler, which would not draw it again: queue it
    failed = {t.params.get("share") for t in study.trials if t.state == optuna.trial.TrialState.FAIL}
    for share in left:
        if share in failed:
            study.enqueue_trial({"share": share})
    if left:
        study.optimize(objective, n_trials=len(left))
    rows = []
    for t in study.trials:
        if t.state == optuna.trial.TrialState.COMPLETE:
            ckf, trace = t.user_attrs["ckf_mpjpe"], t.user_attrs["trace_mpjpe"]
            rows.append((float(t.params["share"]), ckf / trace, ckf, trace))
    return sorted(rows)


def _yaml_values(observation: dict) -> dict:
    keep = list(RANGES) + list(CHOSEN) + ["definition_offset", "pose_bias"]
    return {k: round(float(observation[k]), 5) for k in keep if k in observation}


def calibrate(cfg, overrides: list[str], trials: int = 300, learned_trials: int = 0, progress: bool = True) -> int:
    """Run stage 1 (and stage 2 when ``learned_trials`` > 0); write reports/calibration_<dataset>.{md,yaml}."""
    import yaml

    if cfg.dataset.name not in CALIBRATION_SETS:
        raise ValueError(f"calibration runs on dataset={' or dataset='.join(CALIBRATION_SETS)} (the datasets the "
                         f"observation model serves); got dataset={cfg.dataset.name}")
    t0 = time.perf_counter()
    share = systematic_share(cfg.observation)
    study, observation, m = fit_observation(cfg, trials, share, progress)
    learned = []
    if learned_trials > 0:
        learned = fit_learned(cfg, overrides, observation, learned_trials, progress)
        best_share = min(learned, key=lambda r: abs(r[1] - LEARNED_ROW[2]))[0]
        if abs(best_share - share) > 1e-9:
            total = float(np.hypot(observation["definition_offset"], observation["pose_bias"]))
            observation = {**observation, **split_pose_error(total, best_share)}
            share = best_share
    values = _yaml_values(observation)
    out = Path(cfg.reports_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"calibration_{cfg.dataset.name}"
    outputs.write_text(out / f"{stem}.yaml", yaml.safe_dump(values, sort_keys=False))
    lines = ["# Observation-model calibration", "",
             f"`osdbench data calibrate --trials {trials} --learned-trials {learned_trials}` "
             f"({time.perf_counter() - t0:.0f}s this run). Stage 1: Optuna TPE (multivariate), "
             f"{len(study.trials)} trials in all, objective = weighted sum of squared relative errors to the "
             f"paper's TRACE rows of Table 1 and Table 5, on a calibration set of {CALIBRATION_SETS[cfg.dataset.name]}"
             ", under the benchmark's protocol "
             f"(align={cfg.dataset.align}, {cfg.dataset.window}-frame windows at {cfg.dataset.fps:g} Hz, "
             f"model.skeleton={cfg.model.skeleton}).", "",
             "| metric | raw observation (calibrated) | paper TRACE | ratio | weight |", "|---|---|---|---|---|"]
    for k, (v, w) in TARGETS.items():
        lines.append(f"| {k} | {m[k]:.1f} | {v} | {m[k] / v:.2f} | {w if w else 'reported: ' + NOT_TARGETS[k]} |")
    lines += ["", f"Objective at the optimum: {objective_value(m):.4f}.", ""]
    if learned:
        lines += ["## Stage 2: the learned target (cKF 1/1 MPJPE / TRACE MPJPE; paper "
                  f"{LEARNED_ROW[2]:.3f})", "",
                  "One training per systematic share s (default profile, seed 0, scored on "
                  + ("the validation split" if "evaluate_on" in cfg.dataset else "the benchmark's own test split")
                  + "):", "",
                  "| share s | cKF 1/1 MPJPE | TRACE MPJPE | ratio | paper |", "|---|---|---|---|---|"]
        for s, r, ckf, trace in learned:
            lines.append(f"| {s:.2f} | {ckf:.1f} | {trace:.1f} | {r:.3f} | {LEARNED_ROW[2]:.3f} |")
        lines += ["", f"Chosen: s = {share:.2f}.", ""]
    lines += ["## Parameters (the defaults in `configs/observation/trace_like.yaml`)", "",
              "| parameter | value | how chosen |", "|---|---|---|"]
    for k, v in values.items():
        if k in CHOSEN:
            how = f"chosen: {CHOSEN[k][1]}"
        elif k in ("definition_offset", "pose_bias"):
            how = (f"stage 1 fits their RMS total E = {np.hypot(values['definition_offset'], values['pose_bias']):.4f}"
                   f"; the split by the systematic share s = {share:.2f} " +
                   ("(stage 2)" if learned else "(held fixed; run stage 2 to fit it)"))
        else:
            how = f"stage 1 (range {RANGES[k][0]}–{RANGES[k][1]})"
        lines.append(f"| {k} | {v} | {how} |")
    outputs.write_text(out / f"{stem}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    print(json.dumps({"objective": objective_value(m), "share": share}))
    return 0
