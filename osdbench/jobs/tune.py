"""``osdbench tune study=X``: Optuna studies over ``configs/study/`` search spaces.

* TPE sampler (seeded), trials stored in the RDB storage of the sweeps (resumable: the same command
  continues the study up to ``study.n_trials`` completed trials);
* trainable rows are pruned per epoch with optuna-integration's ``PyTorchLightningPruningCallback``
  on the validation loss;
* tuning never sees the test split: for the synthetic dataset the last training subject becomes the
  validation split (``n_subjects`` is cut below the test subjects); for cmu its validation subjects
  (``dataset.val_subjects``) are evaluated and its test subjects dropped;
* best parameters go to ``reports/tune_<study>.yaml``, with an importance (or, for one parameter, a
  response) plot ``reports/tune_<study>.png``.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import optuna
from optuna.trial import TrialState

from osdbench.jobs.sweep import _extra_overrides, make_storage, storage_url
from osdbench.plumbing import outputs
from osdbench.plumbing.config import ConfigError, compose
from osdbench.plumbing.outputs import csv_suffix

log = logging.getLogger("osdbench.jobs.tune")


def validation_overrides(cfg) -> list[str]:
    """Overrides that evaluate on a validation split (no test data): dataset=cmu's validation subjects, or
    dataset=synthetic's last training subject held out."""
    if cfg.dataset.name == "cmu":
        return ["dataset.evaluate_on=val"]
    if cfg.dataset.name != "synthetic":
        raise ConfigError("tune evaluates on a validation split of dataset=cmu or dataset=synthetic; got "
                          f"dataset={cfg.dataset.name}")
    first_test = min(int(s) for s in cfg.dataset.test_subjects)
    if first_test < 2:
        raise ConfigError("tune needs at least two training subjects before the first test subject")
    return [f"dataset.n_subjects={first_test}", f"dataset.test_subjects=[{first_test - 1}]"]


def _split_name(cfg, held_out: list[str]) -> str:
    if cfg.dataset.name == "cmu":
        return "validation subjects " + " ".join(str(u) for u in cfg.dataset.val_subjects)
    return "validation subject " + held_out[1].split("=")[1]


def suggest(trial: optuna.Trial, params) -> list[str]:
    out = []
    for key, spec in params.items():
        kind = spec["type"]
        if kind == "float":
            v = trial.suggest_float(key, float(spec["low"]), float(spec["high"]), log=bool(spec.get("log")))
            out.append(f"{key}={v!r}")
        elif kind == "int":
            out.append(f"{key}={trial.suggest_int(key, int(spec['low']), int(spec['high']))}")
        elif kind == "categorical":
            out.append(f"{key}={trial.suggest_categorical(key, list(spec['choices']))}")
        elif kind == "float_list":
            vals = [trial.suggest_float(f"{key}[{i}]", float(spec["low"]), float(spec["high"]),
                                        log=bool(spec.get("log"))) for i in range(int(spec["size"]))]
            out.append(f"{key}=[{','.join(repr(v) for v in vals)}]")
        else:
            raise ConfigError(f"study parameter {key}: unknown type {kind!r} (float, int, categorical, float_list)")
    return out


def study_identity(cfg, overrides: list[str]) -> tuple[list[str], list[str], str]:
    """(the user's overrides for each trial, the study's base overrides the user did not override, study name).

    The user's overrides win over the study's (same key or group: the study's is dropped); the name covers
    the overrides that change results, so other configurations get other studies."""
    st = cfg.study
    base = [o for o in overrides if not o.startswith(("study=", "study.", "storage=", "n_workers="))]
    user_keys = {o.lstrip("+~").split("=", 1)[0] for o in base}
    study_base = [o for o in st.base_overrides if o.lstrip("+~").split("=", 1)[0] not in user_keys]
    extra = _extra_overrides([o for o in overrides if not o.startswith(("study=", "study."))])
    tag = hashlib.sha256(json.dumps(extra).encode()).hexdigest()[:8]
    return base, study_base, f"tune-{st.name}-{cfg.dataset.name}-{cfg.get('profile_name', 'default')}-{tag}"


def main(overrides: list[str]) -> int:
    import yaml

    from osdbench.plumbing.outputs import require_writable
    from osdbench.training.runner import resolve_device, run

    cfg = compose(overrides)
    resolve_device(cfg)
    for folder in (cfg.reports_dir, cfg.runs_dir):  # before the trials, not after
        require_writable(folder)
    st = cfg.study
    base, study_base, name = study_identity(cfg, overrides)
    held_out = validation_overrides(cfg)
    storage = make_storage(storage_url(cfg))
    try:
        n_before = len(optuna.load_study(study_name=name, storage=storage).trials)
    except KeyError:
        n_before = 0
    # a resumed study continues with a fresh random stream instead of proposing its first trials again
    study = optuna.create_study(study_name=name, storage=storage, direction=str(st.direction),
                                sampler=optuna.samplers.TPESampler(seed=int(cfg.seed) + n_before),
                                pruner=optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=1),
                                load_if_exists=True)

    def objective(trial: optuna.Trial) -> float:
        from optuna_integration.pytorch_lightning import PyTorchLightningPruningCallback

        picked = suggest(trial, st.params)
        rcfg = compose(study_base + base + held_out + picked
                       + [f"name=tune-{st.name}/trial{trial.number}", "trainer.validate=true"])
        callbacks = [PyTorchLightningPruningCallback(trial, monitor="val/loss")] if st.get("pruning") else []
        result = run(rcfg, progress=False, print_table=False, callbacks=callbacks)
        trial.set_user_attr("result", json.dumps(result["metrics"]))
        return float(result["metrics"][str(st.objective)]["mean"])

    done = len(study.get_trials(states=(TrialState.COMPLETE, TrialState.PRUNED)))
    todo = max(0, int(st.n_trials) - done)
    print(f"study {name}: {done} trials done, running {todo} more; storage {storage_url(cfg)}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study.optimize(objective, n_trials=todo, show_progress_bar=True, catch=())
    best = study.best_trial
    out = Path(cfg.reports_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"study": name, "objective": str(st.objective), "best_value": float(best.value),
               "best_params": {k: float(v) if isinstance(v, float) else v for k, v in best.params.items()},
               "n_trials": len(study.trials), "split": _split_name(cfg, held_out)}
    stem = f"tune_{st.name}{csv_suffix(cfg)}"  # smoke / other-dataset studies never replace the default's files
    outputs.write_text(out / f"{stem}.yaml", yaml.safe_dump(summary, sort_keys=False))
    plot_study(study, out / f"{stem}.png")
    print(yaml.safe_dump(summary, sort_keys=False))
    return 0


def plot_study(study, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = study.get_trials(states=(TrialState.COMPLETE,))
    names = sorted({k for t in trials for k in t.params})
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if len(names) == 1:
        xs = [t.params[names[0]] for t in trials]
        ax.scatter(xs, [t.value for t in trials])
        ax.set(xscale="log", xlabel=names[0], ylabel="objective", title=f"{study.study_name}: response")
    elif len(trials) >= 2:
        imp = optuna.importance.get_param_importances(study)
        ax.barh(list(imp)[::-1], list(imp.values())[::-1])
        ax.set(xlabel="importance (fANOVA)", title=f"{study.study_name}: parameter importance")
    fig.tight_layout()
    outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
