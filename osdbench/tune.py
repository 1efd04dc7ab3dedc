"""``osdbench tune study=X``: Optuna studies over ``configs/study/`` search spaces.

* TPE sampler (seeded), trials stored in the RDB storage of the sweeps (resumable: the same command
  continues the study up to ``study.n_trials`` completed trials);
* trainable rows are pruned per epoch with optuna-integration's ``PyTorchLightningPruningCallback``
  on the validation loss;
* tuning never sees the test split: for the synthetic dataset the last training subject becomes the
  validation split (``n_subjects`` is cut below the test subjects);
* best parameters go to ``reports/tune_<study>.yaml``, with an importance (or, for one parameter, a
  response) plot ``reports/tune_<study>.png``.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import optuna
from optuna.trial import TrialState

from osdbench.config import ConfigError, compose
from osdbench.sweep import make_storage, storage_url

log = logging.getLogger("osdbench.tune")


def validation_overrides(cfg) -> list[str]:
    """Overrides that turn the last training subject into the evaluation split (no test data)."""
    if cfg.dataset.name != "synthetic":
        raise ConfigError(f"tune holds out a validation subject of dataset=synthetic; got dataset={cfg.dataset.name}")
    first_test = min(int(s) for s in cfg.dataset.test_subjects)
    if first_test < 2:
        raise ConfigError("tune needs at least two training subjects before the first test subject")
    return [f"dataset.n_subjects={first_test}", f"dataset.test_subjects=[{first_test - 1}]"]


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


def main(overrides: list[str]) -> int:
    import yaml

    from osdbench.runner import run

    cfg = compose(overrides)
    st = cfg.study
    base = [o for o in overrides if not o.startswith(("study=", "study.", "storage=", "n_workers="))]
    held_out = validation_overrides(cfg)
    storage = make_storage(storage_url(cfg))
    name = f"tune-{st.name}-{cfg.dataset.name}-{cfg.get('profile_name', 'default')}"
    study = optuna.create_study(study_name=name, storage=storage, direction=str(st.direction),
                                sampler=optuna.samplers.TPESampler(seed=int(cfg.seed)),
                                pruner=optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=1),
                                load_if_exists=True)

    def objective(trial: optuna.Trial) -> float:
        from optuna_integration.pytorch_lightning import PyTorchLightningPruningCallback

        picked = suggest(trial, st.params)
        rcfg = compose(base + list(st.base_overrides) + held_out + picked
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
               "n_trials": len(study.trials), "split": "validation subject " + held_out[1].split("=")[1]}
    (out / f"tune_{st.name}.yaml").write_text(yaml.safe_dump(summary, sort_keys=False))
    plot_study(study, out / f"tune_{st.name}.png")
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
