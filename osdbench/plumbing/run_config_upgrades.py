"""What a run's config means when it was written before a key existed: one table, applied where a system is built.

A config composed from ``configs/`` has every key (the YAML is the one source of defaults). A run's saved config
(``runs/<name>/config.yaml``, the shipped model's) has the keys of its day; a key added later keeps that run
meaning what it meant when it was trained: the value the code behaved as before the key existed, which is not
the new default. Each row: the key, that value, the section's ``name`` it applies to (None: every option) and
the issue that added it (None: before issue 53, when each fell back where it was read).
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf, open_dict

#: (key, value for a config written before it, the section's ``name`` it applies to or None, issue)
UPGRADES: tuple[tuple[str, object, str | None, int | None], ...] = (
    ("model.after_gap", "continue", None, None),
    ("model.reference_after_gap", "target", None, None),
    ("model.root_position", "filtered", None, None),
    ("model.gain_reads_sizes", False, None, None),
    ("model.gain_reads_gap", False, None, None),
    ("model.feet_frame", "world", None, None),
    ("model.feet_unit", None, None, None),
    ("model.contact_prior", "none", None, None),
    ("model.contact_prior_rule", None, None, None),
    ("model.contact_prior_feet", "loop", None, None),
    ("model.skeleton", "average", None, None),
    ("model.learn_observation_matrices", True, None, None),
    ("model.root_scale", "none", None, None),
    ("model.root_scale_power", 1.0, None, None),
    ("model.initial_state", "observation", None, None),
    ("model.initial_velocity", "zero", None, None),
    ("dynamics.control.damping", "absolute", None, None),
    ("dynamics.contacts.no_slip", False, None, None),
    ("dynamics.contacts.ground", "none", None, None),
    ("dynamics.contacts.ground_point", "lowest", None, None),
    ("dynamics.contacts.support", "authors", None, None),
    ("dynamics.contacts.support_floor", 0.1, None, None),
    ("character.urdf", None, None, 53),
    ("character.frame", "ours", None, 53),
    ("dynamics.integration.pd_error", "rotation_vector", None, 53),
    ("dynamics.gains.per_coordinate", False, None, 53),
    ("dynamics.priors.root_angular_velocity", "world", None, 53),
    ("model.contact_temperature", 1.0, None, 53),
    ("model.heads", "ours", None, 53),
    ("model.head_width", 128, None, 53),
    ("filter.architecture", "projected", "kalmannet", 53),
    ("filter.head_width", 128, "kalmannet", 53),
)


def upgrade(cfg: DictConfig) -> DictConfig:
    """``cfg`` with every key of :data:`UPGRADES` it lacks set to its value before the key existed (in place; a
    key whose section is absent, e.g. ``dynamics.gains`` of ``dynamics=none``, is left out)."""
    for key, value, option, _issue in UPGRADES:
        section, _, leaf = key.rpartition(".")
        node = OmegaConf.select(cfg, section)
        if not isinstance(node, DictConfig) or leaf in node:
            continue
        top = OmegaConf.select(cfg, key.split(".")[0])
        if option is not None and (not isinstance(top, DictConfig) or top.get("name") != option):
            continue
        with open_dict(node):
            node[leaf] = value
    return cfg
