"""What a run's config means when it was written before a key existed: one table, applied where a system is built.

A config composed from ``configs/`` has every key (the YAML is the one source of defaults). A run's saved config
(``runs/<name>/config.yaml``, the shipped model's) has the keys of its day; a key added later keeps that run
meaning what it meant when it was trained: the value the code behaved as before the key existed, which is not
the new default. Each row: the key, that value, the section's ``name`` it applies to (None: every option) and
the issue that added it.

(Older keys still fall back where they are read: ``model.get(...)`` in ``osdbench/method/system.py`` and
``osdbench/simulators/dynamics.py``; they move here as those modules are next touched.)
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf, open_dict

#: (key, value for a config written before it, the section's ``name`` it applies to or None, issue)
UPGRADES: tuple[tuple[str, object, str | None, int], ...] = (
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
