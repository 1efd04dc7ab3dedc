"""``osdbench model export RUN_DIR`` / ``osdbench model show [MODEL]``: a trained run as a shipped model.

Export reads the run's ``config.yaml``, ``checkpoints/final.ckpt`` and ``metrics.json`` (through
:func:`osdbench.training.runner.load_system`, so a damaged run is one line) and writes a model folder
(:mod:`osdbench.method.pretrained`): the card records the training ``command`` (``--command``), the commit the
run was trained at, its dataset and observation model, its test-split metrics, and the weightless loop rules
``--set`` changed (``loop_rules``: the model refines by them). Without ``--out`` it
replaces the package's model ``--name`` (``osdbench/models/<name>/``), which ``osdbench refine INPUT`` and
``OnlineTracker.from_pretrained()`` load.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from omegaconf import OmegaConf

from osdbench.method import pretrained

#: test-split metrics copied from the run into the card
CARD_METRICS = ("mpjpe", "mpjpe_g", "mpjpe_pa", "grp", "accel", "gd", "skating")
#: the loop's rules without weights that ``--set`` may change at export (the model then refines by them; the
#: card lists them, and its test metrics stay the run's, as trained)
WEIGHTLESS_RULES = ("model.root_position", "model.after_gap", "model.reference_after_gap")


def parse_rules(pairs: list[str] | None) -> dict[str, str]:
    """``["model.root_position=observed", ...]`` -> {key: value}; a key outside :data:`WEIGHTLESS_RULES` (one
    that would change what the weights mean) or a pair without ``=`` is refused in one line."""
    rules = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or key not in WEIGHTLESS_RULES:
            raise ValueError(f"--set {pair!r}: expected KEY=VALUE with KEY one of {', '.join(WEIGHTLESS_RULES)} "
                             "(the loop's rules without weights)")
        rules[key] = value
    return rules


def export(run_dir: str | Path, command: str, name: str = pretrained.DEFAULT, out: str | Path | None = None,
           known_issue: str | None = None, rules: dict[str, str] | None = None, force: bool = False) -> Path:
    """Write the run as a model folder (module docstring); ``known_issue``: one line the card keeps and refine
    prints whenever the model is used (what a user must know, e.g. where it is measured to fail); ``rules``:
    weightless loop rules the model refines by instead of the run's (:func:`parse_rules`; the card's
    ``loop_rules``), checked by the config schema and built with the run's weights. An existing model folder is
    replaced only with ``force``, and then copied first to ``.backups/<name>-<time>/`` beside it."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config_schema import validate
    from osdbench.training.runner import load_system, run_config

    target = export_target(name, out, force)
    run_dir = Path(run_dir)
    system = load_system(run_dir)
    cfg = run_config(run_dir)
    if rules:
        for key, value in rules.items():
            OmegaConf.update(cfg, key, value, force_add=True)
        problems = validate(cfg)
        if problems:
            raise ValueError(f"--set: {problems[0]}")
        trained = system
        system = OSDSystem.from_config(cfg).eval()
        system.load_state_dict(trained.state_dict())  # the same weights: the rules have none
    metrics_path = run_dir / "metrics.json"
    if not metrics_path.exists():
        raise FileNotFoundError(f"{metrics_path}: the run has not been evaluated; run `osdbench run` with its "
                                "overrides first (the card records its test metrics)")
    result = json.loads(metrics_path.read_text())
    commit = str(result.get("git_commit", "unknown"))
    if commit.endswith("-dirty") or commit == "unknown":
        raise ValueError(f"{metrics_path}: trained at commit {commit!r}; a shipped model must come from a "
                         "committed checkout (commit, then train it again)")
    summary = result.get("metrics", {})
    card = {
        "name": name, "command": command, "git_commit": commit, "trained_from_run": str(run_dir),
        "filter": str(cfg.filter.name), "dynamics": str(cfg.dynamics.name), "dataset": str(cfg.dataset.name),
        "observation": str(cfg.observation.name), "profile": str(cfg.get("profile_name", "?")),
        "fps": float(cfg.dataset.fps), "train_time_s": float(result.get("train_time_s", 0.0)),
        "n_params": int(result.get("n_params", 0)), "test_split": str(cfg.dataset.get("evaluate_on", "test")),
        "test_metrics": {k: round(summary[k]["mean"], 2) for k in CARD_METRICS if k in summary},
    }
    if rules:
        card["loop_rules"] = dict(rules)
    if known_issue:
        card["known_issue"] = str(known_issue)
    backup_model(target)
    return pretrained.write_model(target, system, OmegaConf.create(OmegaConf.to_container(cfg, resolve=True)), card)


#: a model's name: one folder name
MODEL_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def export_target(name: str, out: str | Path | None, force: bool) -> Path:
    """The folder ``export`` writes, checked before anything is loaded: ``--name`` one plain folder name (the
    model stays inside ``osdbench/models/``), ``--out`` not a file, an existing model replaced only with
    ``--force``."""
    if not MODEL_NAME.match(str(name)) or str(name) in (".", ".."):
        raise ValueError(f"--name {name!r}: a model's name is one folder name (letters, digits, _ . -), e.g. "
                         "--name walk_v2; use --out PATH to write elsewhere")
    target = Path(out) if out is not None else pretrained.MODELS_DIR / str(name)
    if target.exists() and not target.is_dir():
        raise ValueError(f"--out {target}: a file stands there; give a folder path (it is created)")
    if (target / pretrained.CARD).exists() and not force:
        which = "the shipped model" if target.resolve().parent == pretrained.MODELS_DIR.resolve() else "a model"
        raise ValueError(f"{target}: {which} {target.name!r} is there; pass --force to replace it (it is copied to "
                         f"{target.parent / BACKUPS}/ first), or --name / --out for a new one")
    return target


#: the folder beside a replaced model that keeps its earlier copies
BACKUPS = ".backups"


def backup_model(target: Path) -> Path | None:
    """Copy the model folder at ``target`` (if any) to ``<parent>/.backups/<name>-<UTC time>/``; returns it."""
    import shutil
    import time

    if not (target / pretrained.CARD).exists():
        return None
    dest = target.parent / BACKUPS / f"{target.name}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"
    shutil.copytree(target, dest, dirs_exist_ok=True)
    print(f"kept the model it replaces at {dest}", flush=True)
    return dest


def show(model: str = pretrained.DEFAULT) -> str:
    """The model card as text (and whether it fits this code: it is loaded)."""
    loaded = pretrained.load_pretrained(model)
    card = loaded.card
    lines = [f"{loaded.path}: {card.get('filter')} + {card.get('dynamics')}, trained on {card.get('dataset')} "
             f"({card.get('observation')} observations) by {pretrained.model_code(card)}",
             f"  command: {card.get('command')}"]
    metrics = card.get("test_metrics", {})
    if metrics:
        lines.append(f"  {card.get('dataset')} {card.get('test_split', 'test')} split: "
                     + ", ".join(f"{k} {v:.1f}" for k, v in metrics.items()))
    if card.get("loop_rules"):
        lines.append("  refines with (set at export; the metrics above are the run's, as trained): "
                     + ", ".join(f"{k}={v}" for k, v in card["loop_rules"].items()))
    if card.get("known_issue"):
        lines.append(f"  known issue: {card['known_issue']}")
    lines.append("  held-out estimators: docs/models.md")
    return "\n".join(lines)
