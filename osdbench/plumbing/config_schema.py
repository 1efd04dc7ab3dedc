"""The typed schema of the composed config: every key's type and range, checked once after composing.

:func:`validate` returns one line per problem, each naming the key, the value and what is allowed;
:func:`osdbench.plumbing.config.compose` raises them as one
:class:`~osdbench.plumbing.config.ConfigError` (the CLI exits 2).
A rule applies only where its key exists (a dataset without ``ik_iters`` is not asked for one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from omegaconf import DictConfig, ListConfig, OmegaConf


@dataclass(frozen=True)
class Rule:
    key: str
    kind: str  # int | number | bool | choice | int_list | number_list | workers | str | str_list | value
    allowed: str                                # the range, as the message says it
    ok: Callable[[Any], bool] = lambda v: True
    choices: tuple = ()


def positive(v):
    return v > 0


#: the highest frame rate (Hz) a config or an input may name: above it a recording's frames are not motion but
#: a typo (and its buffers would not fit in memory)
MAX_FPS = 1000.0


def relative_inside(v: str) -> bool:
    """A path that stays inside the folder it is joined to: relative, with no ``..`` part."""
    from pathlib import PurePosixPath, PureWindowsPath

    p = PurePosixPath(v.replace("\\", "/"))
    return not (p.is_absolute() or PureWindowsPath(v).drive or ".." in p.parts)


def _in_memory_sqlite(url: str) -> bool:
    return url.startswith("sqlite") and (url.rstrip("/").endswith(":memory:") or url.rstrip("/") in
                                         ("sqlite:", "sqlite://"))


#: the fields each type of a study's search range needs
SEARCH_RANGE_FIELDS = {"float": ("low", "high"), "int": ("low", "high"), "categorical": ("choices",),
                       "float_list": ("low", "high", "size")}


def _search_range_ok(v) -> bool:
    return isinstance(v, dict) and v.get("type") in SEARCH_RANGE_FIELDS and all(
        f in v for f in SEARCH_RANGE_FIELDS[v["type"]])


RULES: tuple[Rule, ...] = (
    Rule("seed", "int", "an integer in [0, 2^32)", lambda v: 0 <= v < 2 ** 32),
    Rule("seeds", "int_list", "a non-empty list of distinct integers in [0, 2^32), e.g. [0,1,2]",
         lambda v: len(v) > 0 and len(set(v)) == len(v) and all(0 <= x < 2 ** 32 for x in v)),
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
    Rule("dataset.fps", "number", f"a number in (0, {MAX_FPS:g}] (Hz)", lambda v: 0 < v <= MAX_FPS),
    Rule("dataset.window", "int", "an integer >= 2", lambda v: v >= 2),
    Rule("dataset.stride", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dataset.seed", "int", "an integer in [0, 2^32) (numpy seeds its generator with it)",
         lambda v: 0 <= v < 2 ** 32),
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
    Rule("dataset.draw_schedule", "choice", "one of all, per_epoch", choices=("all", "per_epoch")),
    Rule("dataset.eval_draws", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dynamics.control.damping", "choice", "one of absolute, relative, relative_root",
         choices=("absolute", "relative", "relative_root")),
    Rule("dynamics.contacts.no_slip", "bool", "true or false"),
    Rule("dynamics.contacts.ground_point", "choice", "one of lowest, mean", choices=("lowest", "mean")),
    Rule("dynamics.contacts.support", "choice", "one of authors, shared", choices=("authors", "shared")),
    Rule("dynamics.contacts.support_floor", "number", "a finite number in (0, 2]", lambda v: 0 < v <= 2),
    Rule("dynamics.contacts.ground", "choice", "one of none, contacts, lowest_foot",
         choices=("none", "contacts", "lowest_foot")),
    Rule("dataset.calibration_every", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dataset.align", "choice", "one of window, recording", choices=("window", "recording")),
    Rule("eval_from_frame", "int", "0 or 1", lambda v: v in (0, 1)),
    Rule("character.inertia", "choice", "one of authors, shapes", choices=("authors", "shapes")),
    Rule("character.frame", "choice", "one of authors, ours", choices=("authors", "ours")),
    Rule("character.urdf", "value", "null or the path of an existing URDF file",
         lambda v: v is None or (isinstance(v, str) and Path(v).is_file())),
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
    Rule("filter.architecture", "choice", "one of authors, projected", choices=("authors", "projected")),
    Rule("filter.head_width", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("filter.dropout", "number", "a number in [0, 1)", lambda v: 0 <= v < 1),
    Rule("filter.init_weight_std", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("model.state_input", "choice", "one of authors, compact", choices=("authors", "compact")),
    Rule("model.gain_input", "choice", "one of authors, compact", choices=("authors", "compact")),
    Rule("model.innovation", "choice", "one of product, linear, geodesic", choices=("product", "linear", "geodesic")),
    Rule("model.skeleton", "choice", "one of subject, average", choices=("subject", "average")),
    Rule("model.reset.rule", "choice", "one of authors, ours", choices=("authors", "ours")),
    Rule("model.after_gap", "choice", "one of continue, restart", choices=("continue", "restart")),
    Rule("model.reference_after_gap", "choice", "one of target, prediction", choices=("target", "prediction")),
    Rule("model.root_position", "choice", "one of filtered, observed", choices=("filtered", "observed")),
    Rule("model.root_scale", "choice", "one of none, subject", choices=("none", "subject")),
    Rule("model.root_scale_power", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("model.initial_state", "choice", "one of observation, learned", choices=("observation", "learned")),
    Rule("model.initial_velocity", "choice", "one of zero, observed, learned", choices=("zero", "observed", "learned")),
    Rule("model.reset.threshold", "number", "a finite number > 0 (rad)", positive),
    Rule("model.hidden", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("model.gru_size", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("model.n_layers", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("model.inertia_bias_scale", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("trainer.loss.form", "choice", "one of authors, paper, quamo", choices=("authors", "paper", "quamo")),
    Rule("trainer.loss.quamo_weights", "number_list", "a list of 4 finite numbers >= 0",
         lambda v: len(v) == 4 and min(v) >= 0),
    Rule("trainer.weight_decay", "value", "null or a number >= 0",
         lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0)),
    Rule("trainer.warmup_lr", "value", "null or a number > 0",
         lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0)),
    Rule("trainer.loss.acc_per_frame", "bool", "true or false"),
    Rule("trainer.loss.tracking_t_term", "choice", "one of root, state", choices=("root", "state")),
    Rule("trainer.loss.sequence_weight", "choice", "one of none, observation", choices=("none", "observation")),
    Rule("trainer.loss.sequence_weight_floor", "number", "a number in (0, 1]", lambda v: 0 < v <= 1),
    Rule("trainer.max_epochs", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("trainer.batch_size", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("trainer.lr", "number", "a finite number > 0", positive),
    Rule("trainer.warmup_epochs", "int", "an integer >= 0", lambda v: v >= 0),
    Rule("trainer.milestones", "int_list", "a list of integers >= 0", lambda v: all(m >= 0 for m in v)),
    Rule("trainer.gamma", "number", "a finite number > 0", positive),
    Rule("trainer.grad_clip", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("trainer.num_workers", "int", "an integer >= 0", lambda v: v >= 0),
    Rule("trainer.limit_train_batches", "value", "a fraction in (0, 1] or an integer count >= 1",
         lambda v: (isinstance(v, int) and not isinstance(v, bool) and v >= 1)
         or (isinstance(v, float) and 0 < v <= 1)),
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
    Rule("dynamics.gains.per_coordinate", "bool", "true or false"),
    Rule("dynamics.contacts.jacobian", "choice", "one of authors, com, predicted, pinocchio",
         choices=("authors", "com", "predicted", "pinocchio")),
    Rule("dynamics.contacts.grf_compensation", "number", "a finite number in [0, 0.5)", lambda v: 0 <= v < 0.5),
    Rule("dynamics.integration.substeps", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dynamics.integration.substep_error", "choice", "one of reevaluate, fixed", choices=("reevaluate", "fixed")),
    Rule("dynamics.integration.pd_error", "choice", "one of quaternion_vector, rotation_vector",
         choices=("quaternion_vector", "rotation_vector")),
    Rule("dynamics.integration.quat_mode", "choice", "one of linear, exp", choices=("linear", "exp")),
    Rule("dynamics.integration.velocity_limit", "number", "a finite number > 0", positive),
    Rule("dynamics.priors.mass_regularization", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("dynamics.priors.bias_velocity_scale", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("dynamics.priors.root_angular_velocity", "choice", "one of body, world", choices=("body", "world")),
    Rule("dynamics.priors.threads", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dynamics.inertia_bias", "bool", "true or false"),
    Rule("dynamics.quaternion_integration", "choice", "one of exact, first_order, authors_exact",
         choices=("exact", "first_order", "authors_exact")),
    Rule("dynamics.second_order", "bool", "true or false"),
    Rule("dynamics.hidden", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dynamics.init_hidden", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("dynamics.error_dropout", "number", "a number in [0, 1)", lambda v: 0 <= v < 1),
    *(Rule(f"dynamics.{k}", "number_list", "a list of 3 finite numbers >= 0 (translation, root rotation, joints)",
           lambda v: len(v) == 3 and min(v) >= 0) for k in ("kp_ceiling", "kd_ceiling", "ka_ceiling")),
    Rule("dynamics.translation_gain", "number", "a finite number > 0", positive),
    Rule("dynamics.offset_scale", "number", "a finite number >= 0", lambda v: v >= 0),
    Rule("dynamics.angular_velocity_limit", "number", "a finite number > 0 (rad/s)", positive),
    Rule("dynamics.outlier_threshold", "number", "a number in (0, 1] (a quaternion error component)",
         lambda v: 0 < v <= 1),
    Rule("dynamics.frozen_joints", "str_list", "a list of the proxy's joint names (osdbench/core/skeleton.py)"),
    # names, paths and storage
    *(Rule(k, "str", "a non-empty string") for k in (
        "profile_name", "dataset.name", "filter.name", "dynamics.name", "model.name", "observation.name",
        "ablation.name", "ablation.title", "study.name", "runs_dir", "reports_dir", "cache_dir", "dataset.root",
        "dataset.metadata", "dataset.camera_npy", "dataset.session", "dataset.pose_field", "launcher.folder")),
    Rule("name", "str", "a relative path inside runs_dir (no leading /, no '..'), e.g. ckf/row1", relative_inside),
    Rule("storage", "value", "null or a database URL on disk or a server (sqlite:///runs/sweeps.db, "
         "postgresql://...; an in-memory SQLite database is lost when the sweep's workers end)",
         lambda v: v is None or (isinstance(v, str) and "://" in v and not _in_memory_sqlite(v))),
    Rule("eval_dataset", "value", "null or a dataset name (configs/dataset/; the composer checks the name)",
         lambda v: v is None or isinstance(v, str)),
    Rule("study.params.*", "value", "a search range {type: float|int, low, high} or {type: categorical, choices} "
         "or {type: float_list, low, high, size}", lambda v: _search_range_ok(v)),
    # datasets
    Rule("dataset.allow_missing", "bool", "true or false"),
    Rule("dataset.trace_video_rotated", "bool", "true or false"),
    Rule("dataset.trace_thorax", "choice", "one of authors, compose", choices=("authors", "compose")),
    Rule("dataset.trace_track", "value", "auto or a track id >= 1",
         lambda v: v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and v >= 1)),
    Rule("dataset.up_axis", "choice", "one of z, y, -z, -y", choices=("z", "y", "-z", "-y")),
    Rule("dataset.camera", "value", "a camera name", lambda v: isinstance(v, (str, int)) and not isinstance(v, bool)),
    Rule("dataset.camera_index", "int", "an integer >= 0", lambda v: v >= 0),
    Rule("dataset.n_test_subjects", "int", "an integer >= 1 (below dataset.n_subjects)", lambda v: v >= 1),
    Rule("dataset.subactions", "int_list", "a non-empty list of integers >= 1", lambda v: len(v) > 0 and min(v) >= 1),
    *(Rule(f"dataset.{k}", "value", "a list of names", lambda v: isinstance(v, list) and all(
        isinstance(x, (str, int)) and not isinstance(x, bool) for x in v))
      for k in ("actions", "recordings", "train_subjects", "test_subjects", "val_subjects", "train_cameras",
                "test_cameras")),
    Rule("dataset.evaluate_on", "str", "test or val", lambda v: v in ("test", "val")),
    Rule("dataset.max_residual_mm", "number", "a number > 0 (mm)", positive),
    Rule("dataset.max_below_floor_mm", "number", "a number > 0 (mm)", positive),
    Rule("dataset.max_airborne_s", "number", "a number > 0 (seconds)", positive),
    Rule("dataset.families", "str_list", "a non-empty list of motion families", lambda v: len(v) > 0),
    Rule("dataset.test_clips", "value", "null (split by subject) or a list of clip names",
         lambda v: v is None or (isinstance(v, list) and all(isinstance(x, str) for x in v))),
    Rule("dataset.trace_patterns", "str_list", "a non-empty list of path patterns", lambda v: len(v) > 0),
    Rule("dataset.trace_root", "str", "a folder path"),
    # filters and the model
    Rule("filter.fps", "number", f"a number in (0, {MAX_FPS:g}] (Hz)", lambda v: 0 < v <= MAX_FPS),
    Rule("model.complementary_alpha", "value", "null or a number in [0, 1]",
         lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 1)),
    Rule("model.complementary_learnable", "bool", "true or false"),
    Rule("model.heads", "choice", "one of authors, ours", choices=("authors", "ours")),
    Rule("model.head_width", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("model.contact_temperature", "number", "a finite number > 0", positive),
    Rule("model.feed_mass_matrix", "bool", "true or false"),
    Rule("model.learn_bone_lengths", "bool", "true or false"),
    Rule("model.learn_observation_matrices", "bool", "true or false"),
    Rule("model.gain_reads_sizes", "bool", "true or false"),
    Rule("model.gain_reads_gap", "bool", "true or false"),
    Rule("model.feet_frame", "choice", "one of world, root", choices=("world", "root")),
    Rule("model.contact_prior", "choice", "one of none, paper_rule", choices=("none", "paper_rule")),
    Rule("model.contact_prior_feet", "choice", "one of loop, observation", choices=("loop", "observation")),
    Rule("model.contact_prior_rule", "number_list", "a list of 4 finite numbers > 0",
         lambda v: len(v) == 4 and min(v) > 0),
    Rule("model.feet_unit", "value", "null or a length > 0 (m)",
         lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0)),
    Rule("model.observation_noise", "number", "a finite number >= 0", lambda v: v >= 0),
    # training
    Rule("trainer.optimizer", "choice", "one of adamax, adam, adamw, sgd", choices=("adamax", "adam", "adamw", "sgd")),
    Rule("trainer.precision", "value", "32, 64 or bf16-mixed", lambda v: v in (32, 64, "32", "64", "bf16-mixed")),
    Rule("trainer.deterministic", "bool", "true or false"),
    Rule("trainer.validate", "bool", "true or false"),
    Rule("trainer.log_every_n_steps", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("trainer.loss.authors_scale", "number", "a finite number > 0", positive),
    Rule("trainer.loss.authors_weights", "number_list", "a list of 6 finite numbers >= 0",
         lambda v: len(v) == 6 and min(v) >= 0),
    *(Rule(f"trainer.loss.{k}", "number", "a finite number >= 0", lambda v: v >= 0) for k in (
        "w_p_filtered", "w_q_filtered", "w_p_predicted", "w_q_predicted", "w_contact", "w_acc", "w_vel",
        "w_friction")),
    # the observation model: every key is a noise scale >= 0 (validate below); these are shares or rates
    *(Rule(f"observation.{k}", "number", "a number in [0, 1]", lambda v: 0 <= v <= 1) for k in (
        "occluded_limb_share", "ground_snap", "foot_snap", "mean_pose_shrinkage")),
    *(Rule(f"observation.{k}", "number", "a number in [0, 1) (a fraction of the frames)", lambda v: 0 <= v < 1)
      for k in ("dropout_rate",)),
    Rule("observation.randomize", "value", "null or a mapping {intensity, per_key, keys, definition_seed}",
         lambda v: v is None or isinstance(v, dict)),
    *(Rule(f"observation.randomize.{k}", "number_list", "a list [low, high] with 0 < low <= high",
           lambda v: len(v) == 2 and 0 < v[0] <= v[1]) for k in ("intensity", "per_key")),
    Rule("observation.randomize.keys", "str_list", "a list of the observation's noise-scale keys"),
    Rule("observation.randomize.definition_seed", "bool", "true or false"),
    # studies (osdbench tune) and ablations (osdbench sweep)
    Rule("study.direction", "choice", "one of minimize, maximize", choices=("minimize", "maximize")),
    Rule("study.n_trials", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("study.objective", "str", "a metric name"),
    Rule("study.pruning", "bool", "true or false"),
    Rule("study.base_overrides", "str_list", "a list of overrides (key=value)", lambda v: all("=" in x for x in v)),
    Rule("study.params.*.type", "choice", "one of float, int, categorical, float_list",
         choices=("float", "int", "categorical", "float_list")),
    Rule("study.params.*.choices", "value", "a non-empty list", lambda v: isinstance(v, list) and len(v) > 0),
    Rule("study.params.*.low", "number", "a finite number"),
    Rule("study.params.*.high", "number", "a finite number"),
    Rule("study.params.*.log", "bool", "true or false"),
    Rule("study.params.*.size", "int", "an integer >= 1", lambda v: v >= 1),
    Rule("ablation.metrics", "str_list", "a non-empty list of metric names", lambda v: len(v) > 0),
    Rule("ablation.rows", "value", "a list of rows, each {name: ..., overrides: [key=value, ...]}",
         lambda v: isinstance(v, list) and len(v) > 0 and all(
             isinstance(r, dict) and isinstance(r.get("name"), str) and isinstance(r.get("overrides", []), list)
             for r in v)),
    Rule("ablation.cost_column", "bool", "true or false"),
    Rule("ablation.curve.metrics", "str_list", "a non-empty list of metric names", lambda v: len(v) > 0),
    Rule("ablation.curve.x_label", "str", "a non-empty string"),
    Rule("ablation.paper_by_dataset.*.*.*", "value", "a number (the paper's figure) or null",
         lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))),
    Rule("launcher.partition", "value", "null or a partition name", lambda v: v is None or isinstance(v, str)),
    Rule("launcher.mem_gb", "number", "a number > 0 (GB)", positive),
    Rule("launcher.additional_parameters", "value", "a mapping of extra SLURM options", lambda v: isinstance(v, dict)),
    Rule("launcher.array_parallelism", "value", "null or an integer >= 1",
         lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool) and v >= 1)),
)
#: observation-model keys that are not noise scales (everything else numeric there must be finite and >= 0)
OBSERVATION_NON_SCALES = ("name", "randomize")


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
    if rule.kind == "value":
        return bool(rule.ok(v))
    if rule.kind == "str":
        return isinstance(v, str) and v != "" and bool(rule.ok(v))
    if rule.kind == "str_list":
        return isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v) and bool(rule.ok(list(v)))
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
    ("dataset.n_test_subjects", "dataset.n_subjects", lambda n_test, n: n_test < n,
     "an integer below dataset.n_subjects (the others train)"),
)


def matching(cfg: DictConfig, pattern: str):
    """(key, value) of every key of ``cfg`` that ``pattern`` names; ``*`` stands for one level (a name in
    a mapping), e.g. ``study.params.*.low``. A dotted name inside a mapping key (``params: {filter.ratio:
    ...}``) counts as one level."""
    def walk(node, parts, path):
        if not parts:
            yield ".".join(path), node
            return
        if not isinstance(node, DictConfig):
            return
        head, rest = parts[0], parts[1:]
        keys = [str(k) for k in node.keys()] if head == "*" else ([head] if head in node else [])
        for k in keys:
            yield from walk(node[k], rest, path + [k])

    if "*" not in pattern:
        v = OmegaConf.select(cfg, pattern, default="__absent__")
        if not (isinstance(v, str) and v == "__absent__"):
            yield pattern, v
        return
    yield from walk(cfg, pattern.split("."), [])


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
        if not rule.key.startswith(prefix) and not prefix.startswith(rule.key.split("*")[0]):
            continue
        for key, v in matching(cfg, rule.key):
            v = OmegaConf.to_container(v) if isinstance(v, (DictConfig, ListConfig)) else v
            if not _check(rule, v):
                problems.append(f"config key '{key}': {v!r} is not allowed; expected {rule.allowed}")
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
