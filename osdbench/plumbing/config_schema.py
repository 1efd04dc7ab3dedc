"""The typed schema of the composed config: every key's type and range, checked once after composing.

:func:`validate` returns one line per problem, each naming the key, the value and what is allowed;
:func:`osdbench.plumbing.config.compose` raises them as one
:class:`~osdbench.plumbing.config.ConfigError` (the CLI exits 2).
A rule applies only where its key exists (a dataset without ``ik_iters`` is not asked for one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from omegaconf import DictConfig, ListConfig, OmegaConf


@dataclass(frozen=True)
class Rule:
    key: str
    kind: str                                   # int | number | bool | choice | int_list | number_list | workers
    allowed: str                                # the range, as the message says it
    ok: Callable[[Any], bool] = lambda v: True
    choices: tuple = ()


def positive(v):
    return v > 0


RULES: tuple[Rule, ...] = (
    Rule("seed", "int", "an integer"),
    Rule("seeds", "int_list", "a non-empty list of distinct integers, e.g. [0,1,2]",
         lambda v: len(v) > 0 and len(set(v)) == len(v)),
    Rule("device", "choice", "one of cpu, cuda, auto", choices=("cpu", "cuda", "auto")),
    Rule("compile", "bool", "true or false"),
    Rule("plausibility.root_radius", "number", "a number > 0 (metres)", positive),
    Rule("plausibility.max_angle", "number", "a number > 0 (radians)", positive),
    Rule("plausibility.quat_norm_min", "number", "a number in [0, 1]", lambda v: 0 <= v <= 1),
    Rule("plausibility.quat_norm_max", "number", "a number >= 1", lambda v: v >= 1),
    Rule("n_workers", "workers", "auto or an integer >= 1"),
    Rule("threads", "workers", "auto or an integer >= 1"),
    Rule("logger", "choice", "one of csv, tensorboard, mlflow", choices=("csv", "tensorboard", "mlflow")),
    Rule("launcher.name", "choice", "one of local, slurm", choices=("local", "slurm")),
    Rule("launcher.workers", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("launcher.timeout_min", "int", "an integer >= 1 (minutes)", lambda v: v >= 1),
    Rule("launcher.cpus_per_task", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dataset.fps", "number", "a number > 0", positive),
    Rule("dataset.window", "int", "an integer >= 2", lambda v: v >= 2),
    Rule("dataset.stride", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dataset.seed", "int", "an integer"),
    Rule("dataset.n_subjects", "int", "an integer >= 2", lambda v: v >= 2),
    Rule("dataset.clips_per_family", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dataset.clip_seconds", "number", "a number > 0", positive),
    Rule("dataset.bone_scale_sd", "number", "a number in [0, 0.2)", lambda v: 0 <= v < 0.2),
    Rule("dataset.source_fps", "number", "a number > 0", positive),
    Rule("dataset.ik_iters", "int", "an integer >= 0", lambda v: v >= 0),
    Rule("dataset.decimation_offset", "int", "an integer >= 0", lambda v: v >= 0),
    Rule("dataset.timing", "choice", "one of timestamps, source_fps", choices=("timestamps", "source_fps")),
    Rule("dataset.ik_feet.enabled", "bool", "true or false"),
    *(Rule(f"dataset.ik_feet.{k}", "number", "a finite number >= 0", lambda v: v >= 0)
      for k in ("floor", "stance", "slide", "sole", "accept_stance_mm", "accept_below_mm")),
    Rule("dataset.ik_feet.stance_height", "number", "a number > 0 (metres)", positive),
    Rule("dataset.ik_feet.stance_speed", "number", "a number > 0 (m/s)", positive),
    Rule("dataset.train_draws", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dataset.align", "choice", "one of window, recording", choices=("window", "recording")),
    Rule("eval_from_frame", "int", "0 or 1", lambda v: v in (0, 1)),
    Rule("character.inertia", "choice", "one of authors, shapes", choices=("authors", "shapes")),
    Rule("filter.ratio", "number", "a finite number > 0 (Q/R)", positive),
    Rule("filter.sigma", "number", "a finite number > 0", positive),
    Rule("filter.kernel", "int", "an odd integer >= 1", lambda v: v >= 1 and v % 2 == 1),
    Rule("filter.process_noise", "number", "a finite number > 0", positive),
    Rule("filter.measurement_noise", "number", "a finite number > 0", positive),
    Rule("filter.init_diag", "number", "a number in (0, 1)", lambda v: 0 < v < 1),
    Rule("filter.window", "int", "an odd integer >= 3", lambda v: v >= 3 and v % 2 == 1),
    Rule("filter.order", "int", "an integer >= 0 (below filter.window)", lambda v: v >= 0),
    Rule("filter.min_cutoff", "number", "a finite number > 0 (Hz)", positive),
    Rule("filter.d_cutoff", "number", "a finite number > 0 (Hz)", positive),
    Rule("filter.beta", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("filter.dropout", "number", "a number in [0, 1)", lambda v: 0 <= v < 1),
    Rule("filter.init_weight_std", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("model.state_input", "choice", "one of authors, compact", choices=("authors", "compact")),
    Rule("model.gain_input", "choice", "one of authors, compact", choices=("authors", "compact")),
    Rule("model.innovation", "choice", "one of product, linear", choices=("product", "linear")),
    Rule("model.reset.rule", "choice", "one of authors, ours", choices=("authors", "ours")),
    Rule("model.reset.threshold", "number", "a finite number > 0 (rad)", positive),
    Rule("model.hidden", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("model.gru_size", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("model.n_layers", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("model.inertia_bias_scale", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("trainer.loss.form", "choice", "one of authors, paper", choices=("authors", "paper")),
    Rule("trainer.loss.acc_per_frame", "bool", "true or false"),
    Rule("trainer.loss.tracking_t_term", "choice", "one of root, state", choices=("root", "state")),
    Rule("trainer.max_epochs", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("trainer.batch_size", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("trainer.lr", "number", "a finite number > 0", positive),
    Rule("trainer.warmup_epochs", "int", "an integer >= 0", lambda v: v >= 0),
    Rule("trainer.milestones", "int_list", "a list of integers >= 0", lambda v: all(m >= 0 for m in v)),
    Rule("trainer.gamma", "number", "a finite number > 0", positive),
    Rule("trainer.grad_clip", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("trainer.num_workers", "int", "an integer >= 0", lambda v: v >= 0),
    Rule("trainer.limit_train_batches", "number", "a number in (0, 1] or an integer count", positive),
    Rule("dynamics.control.joint_control", "choice", "one of authors, prescribed, torque",
         choices=("authors", "prescribed", "torque")),
    Rule("dynamics.control.torque_scaling", "choice", "one of mass_matrix, total_mass",
         choices=("mass_matrix", "total_mass")),
    Rule("dynamics.control.force_clamp", "number_list", "a list of 3 finite numbers > 0",
         lambda v: len(v) == 3 and min(v) > 0),
    Rule("dynamics.gains.kp_ceiling", "number_list", "a list of 3 finite numbers > 0",
         lambda v: len(v) == 3 and min(v) > 0),
    Rule("dynamics.gains.kd_ceiling", "number_list", "a list of 3 finite numbers > 0",
         lambda v: len(v) == 3 and min(v) > 0),
    Rule("dynamics.gains.temperature", "number", "a finite number > 0", positive),
    Rule("dynamics.gains.learnable", "bool", "true or false"),
    Rule("dynamics.contacts.jacobian", "choice", "one of predicted, pinocchio", choices=("predicted", "pinocchio")),
    Rule("dynamics.contacts.grf_compensation", "number", "a finite number in [0, 0.5)", lambda v: 0 <= v < 0.5),
    Rule("dynamics.integration.substeps", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dynamics.integration.substep_error", "choice", "one of reevaluate, fixed", choices=("reevaluate", "fixed")),
    Rule("dynamics.integration.quat_mode", "choice", "one of linear, exp", choices=("linear", "exp")),
    Rule("dynamics.integration.velocity_limit", "number", "a finite number > 0", positive),
    Rule("dynamics.priors.mass_regularization", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("dynamics.priors.bias_velocity_scale", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("dynamics.priors.threads", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dynamics.inertia_bias", "bool", "true or false"),
)
#: observation-model keys that are not noise scales (everything else numeric there must be finite and >= 0)
OBSERVATION_NON_SCALES = ("name",)


def _typed(kind: str, v: Any) -> tuple[bool, Any]:
    """(is of the kind, the value as that kind) for scalars; numbers must be finite."""
    if kind == "bool":
        return isinstance(v, bool), v
    if kind == "int":
        return isinstance(v, int) and not isinstance(v, bool), v
    if kind == "number":
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        return ok, v
    return True, v


def _check(rule: Rule, v: Any) -> bool:
    if rule.kind == "workers":
        return v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and v >= 1)
    if rule.kind == "choice":
        return v in rule.choices
    if rule.kind in ("int_list", "number_list"):
        if not isinstance(v, (list, tuple)):
            return False
        elem = "int" if rule.kind == "int_list" else "number"
        if not all(_typed(elem, x)[0] for x in v):
            return False
        return rule.ok(list(v))
    ok, val = _typed(rule.kind, v)
    return ok and rule.ok(val)


#: rules between two keys: (key, the other key, test of (value, other), what is allowed)
RELATIONS: tuple[tuple[str, str, Callable[[Any, Any], bool], str], ...] = (
    ("filter.order", "filter.window", lambda order, window: order < window, "an integer below filter.window"),
)


def validate_section(section: str, params: dict) -> list[str]:
    """The rules of one component's section (``filter``, ``dynamics``, ...) applied to its parameters, for
    a component built without composing the whole config (``Registry.build``)."""
    cfg = OmegaConf.create({section: params})
    return validate(cfg, prefix=f"{section}.")


def validate(cfg: DictConfig, prefix: str = "") -> list[str]:
    """One message per invalid key of the composed config (empty when all is well); ``prefix``: only the
    rules of keys under it."""
    problems = []
    for rule in RULES:
        if not rule.key.startswith(prefix):
            continue
        if OmegaConf.select(cfg, rule.key, default="__absent__") == "__absent__":
            continue
        v = OmegaConf.select(cfg, rule.key)
        v = OmegaConf.to_container(v) if isinstance(v, (DictConfig, ListConfig)) else v
        if not _check(rule, v):
            problems.append(f"config key '{rule.key}': {v!r} is not allowed; expected {rule.allowed}")
    for key, other, ok, allowed in RELATIONS:
        v, w = OmegaConf.select(cfg, key, default=None), OmegaConf.select(cfg, other, default=None)
        if key.startswith(prefix) and isinstance(v, int) and isinstance(w, int) and not ok(v, w):
            problems.append(f"config key '{key}': {v!r} is not allowed; expected {allowed} ({w})")
    obs = cfg.get("observation")
    if isinstance(obs, DictConfig):
        for k, v in obs.items():
            if k in OBSERVATION_NON_SCALES:
                continue
            shown = OmegaConf.to_container(v) if isinstance(v, ListConfig) else v
            vals = shown if isinstance(shown, list) else [shown]
            if not all(_typed("number", x)[0] and x >= 0 for x in vals):
                problems.append(f"config key 'observation.{k}': {shown!r} is not allowed; expected finite numbers >= 0")
    return problems
