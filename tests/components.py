"""Components built the way the system builds them: from their YAML (the only source of defaults)."""

from __future__ import annotations

from omegaconf import OmegaConf

import osdbench.filters  # noqa: F401  (registers the filters)
import osdbench.simulators  # noqa: F401  (registers the dynamics)
from osdbench.plumbing.config import compose
from osdbench.plumbing.registry import DYNAMICS, FILTERS


def section(group: str, option: str, *overrides: str) -> dict:
    """``configs/<group>/<option>.yaml`` composed with ``overrides`` (``group.key=value``), as a dict."""
    cfg = compose([f"{group}={option}", *overrides])
    return OmegaConf.to_container(cfg[group], resolve=True)


def dynamics(option: str = "pd", *overrides: str, character_inertia: str = "authors", character_urdf=None,
             character_frame: str = "ours"):
    return DYNAMICS.build(section("dynamics", option, *overrides),
                          provided={"character_inertia": character_inertia, "character_urdf": character_urdf,
                                    "character_frame": character_frame})


def filter_(option: str, *overrides: str, **provided):
    return FILTERS.build(section("filter", option, *overrides), provided=provided or None)
