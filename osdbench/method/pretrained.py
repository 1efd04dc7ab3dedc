"""Shipped trained rows: a closed loop with its weights, usable without training or a run folder.

A model is a folder (``osdbench/models/<name>/`` in the package, or any path) of three files:

* ``card.json``: what it is (``format``, the ``osdbench`` version and ``git_commit`` it was trained and
  exported with, the training ``command``, data, test-split metrics; ``docs/models.md`` renders it);
* ``config.yaml``: the run's resolved config (the system is built from it, as ``osdbench run`` built it);
* ``weights.pt``: the system's ``state_dict`` (float32 tensors, read with ``torch.load(weights_only=True)``).

:func:`load_pretrained` builds the system and loads the weights; a model written by other code (a config this
version cannot build, weights of another layout, a newer format) is one :class:`PretrainedError` line naming
the model's version and this code's, and how to get a matching pair -- never a state-dict traceback.
``osdbench model export RUN_DIR`` writes one (``osdbench/jobs/model_export.py``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch
from omegaconf import OmegaConf

from osdbench import __version__
from osdbench.plumbing.versions import git_commit

#: the shipped models' folder (package data)
MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
#: the layout of a model folder this code reads and writes
FORMAT = 1
CARD, CONFIG, WEIGHTS = "card.json", "config.yaml", "weights.pt"
DEFAULT = "default"
#: the fields every card holds (``write_model`` writes them)
CARD_FIELDS = ("format", "osdbench", "name", "filter", "dynamics")


class PretrainedError(ValueError):
    """A model folder that cannot be used with this code; the message names both versions and the fix."""


@dataclass
class Pretrained:
    """A loaded model: the system (eval mode, CPU), its resolved config, its card and folder."""

    system: torch.nn.Module
    config: object
    card: dict
    path: Path


def shipped() -> list[str]:
    """Names of the models in the package (folders of :data:`MODELS_DIR` holding a card)."""
    return sorted(p.parent.name for p in MODELS_DIR.glob(f"*/{CARD}")) if MODELS_DIR.exists() else []


def locate(model: str | Path) -> Path:
    """The folder of ``model``: a shipped name (``default``) or a path to a model folder."""
    path = Path(model)
    if (path / CARD).exists():
        return path
    if str(model) in shipped():
        return MODELS_DIR / str(model)
    known = ", ".join(shipped()) or "none installed"
    raise PretrainedError(f"{model}: not a shipped model ({known}) nor a folder with {CARD}, {CONFIG} and "
                          f"{WEIGHTS}; pass --model default, or a run folder runs/<name>/seed<k>/")


def this_code() -> str:
    """``osdbench <version> (commit <c>)`` of the running code."""
    return f"osdbench {__version__} (commit {git_commit()})"


def model_code(card: dict) -> str:
    return f"osdbench {card.get('osdbench', '?')} (commit {card.get('git_commit', '?')})"


def _mismatch(path: Path, card: dict, reason: str) -> PretrainedError:
    command = card.get("command")
    retrain = f"retrain it with `{command}` and `osdbench model export`" if command else "export it again"
    return PretrainedError(f"{path}: written by {model_code(card)}, does not fit this {this_code()} ({reason}); "
                           f"install the osdbench it names, or {retrain}")


def read_card(path: Path) -> dict:
    try:
        card = json.loads((path / CARD).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise PretrainedError(f"{path / CARD}: not a readable model card ({str(e).splitlines()[0]}); export the "
                              "model again with `osdbench model export RUN_DIR`") from None
    if not isinstance(card, dict):
        raise PretrainedError(f"{path / CARD}: not a model card (a JSON object); export the model again")
    missing = [k for k in CARD_FIELDS if k not in card]
    if missing:
        raise PretrainedError(f"{path / CARD}: field(s) {', '.join(missing)} missing; not a card `osdbench model "
                              "export` wrote: export the model again")
    fmt = card["format"]
    if not isinstance(fmt, int) or isinstance(fmt, bool) or fmt < 1:
        raise PretrainedError(f"{path / CARD}: field 'format' is {fmt!r}; expected a whole number >= 1 (this code "
                              f"writes {FORMAT}): export the model again")
    return card


def load_pretrained(model: str | Path = DEFAULT) -> Pretrained:
    """The system of a model folder (:func:`locate`), in eval mode on the CPU, with its config and card."""
    from osdbench.method.system import OSDSystem

    path = locate(model)
    card = read_card(path)
    if card["format"] > FORMAT:
        raise _mismatch(path, card, f"model format {card.get('format')}, this code reads {FORMAT}")
    try:
        cfg = OmegaConf.load(path / CONFIG)
        system = OSDSystem.from_config(cfg)
    except Exception as e:  # noqa: BLE001 - a config this version cannot build
        reason = str(e).splitlines()[0][:160] if str(e) else type(e).__name__
        raise _mismatch(path, card, f"its config: {reason}") from None
    try:
        weights = torch.load(path / WEIGHTS, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - missing, truncated or not a state dict
        raise PretrainedError(f"{path / WEIGHTS}: unreadable weights ({str(e).splitlines()[0][:120]}); export the "
                              "model again with `osdbench model export RUN_DIR`") from None
    try:
        system.load_state_dict(weights)
    except RuntimeError as e:
        lines = [x.strip() for x in str(e).splitlines() if x.strip()]
        raise _mismatch(path, card, lines[1][:160] if len(lines) > 1 else lines[0][:160]) from None
    return Pretrained(system.eval(), cfg, card, path)


def write_model(out: Path, system: torch.nn.Module, cfg, card: dict) -> Path:
    """Write a model folder: ``card`` (with ``format``, this code's version and commit, and the config's filter
    and dynamics added where the card does not give them), the resolved
    ``cfg`` and the system's float32 weights."""
    from osdbench.plumbing import outputs

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    weights = {k: (v.float() if v.is_floating_point() else v) for k, v in system.state_dict().items()}
    tmp = out / f".{WEIGHTS}.tmp"
    torch.save(weights, tmp)
    tmp.replace(out / WEIGHTS)
    outputs.write_text(out / CONFIG, OmegaConf.to_yaml(cfg, resolve=True))
    full = {"format": FORMAT, "osdbench": __version__, "git_commit": git_commit(), "filter": str(cfg.filter.name),
            "dynamics": str(cfg.dynamics.name), **card}
    outputs.write_text(out / CARD, json.dumps(full, indent=2) + "\n")
    return out
