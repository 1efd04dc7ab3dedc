"""Config composition over ``configs/`` with Hydra's compose API, and readable errors.

    >>> cfg = compose(["filter=classical_kf", "filter.ratio=10", "profile=smoke"])

Unknown group options or keys raise :class:`ConfigError` with a one-line message listing the valid
choices; the CLI prints it and exits with status 2.
"""

from __future__ import annotations

import copy
import functools
import os
import re
from importlib import resources
from pathlib import Path

import yaml
from omegaconf import DictConfig, OmegaConf

GROUPS = ("dataset", "filter", "dynamics", "model", "trainer", "observation", "profile", "ablation", "study",
          "launcher")


class ConfigError(ValueError):
    """A config problem the user can fix (bad override, missing option); message is one line."""


def _last_subjects(n, k):
    """``${last_subjects:n,k}``: the last k of n subject indices (the synthetic test split)."""
    return OmegaConf.create(list(range(int(n) - int(k), int(n))))


if not OmegaConf.has_resolver("last_subjects"):
    OmegaConf.register_new_resolver("last_subjects", _last_subjects)


def config_dir() -> Path:
    """Absolute path of the installed ``configs/`` folder (``osdbench.configs``)."""
    return Path(str(resources.files("osdbench.configs")))


def root_section(key: str) -> DictConfig:
    """One section of the root ``configs/config.yaml`` as shipped (no composing: for APIs used without a
    composed config, e.g. ``OnlineTracker``'s default plausibility ranges)."""
    return OmegaConf.load(config_dir() / "config.yaml")[key]


@functools.lru_cache(maxsize=None)
def default_choice(group: str, profile: str = "default") -> str | None:
    """The option a config group takes when no override names it: the profile's ``override /<group>`` when
    ``configs/profile/<profile>.yaml`` has one (the smoke profile's dataset), else the root defaults list's."""
    def chosen(path: Path, key: str) -> str | None:
        if not path.is_file():
            return None
        for entry in OmegaConf.load(path).get("defaults", []) or []:
            if not isinstance(entry, str) and key in entry:
                return str(entry[key])
        return None
    return (chosen(config_dir() / "profile" / f"{profile}.yaml", f"override /{group}")
            or chosen(config_dir() / "config.yaml", group))


def group_options(group: str) -> list[str]:
    """Valid option names of a config group (the YAML files in ``configs/<group>/``)."""
    folder = config_dir() / group
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


#: keys a ``+key=value`` override may add (none of the YAML files sets them; the code reads them when given):
#: ``plots`` (report), ``eval_only`` (run: evaluate without training), ``rebuild`` (data build), a study's
#: search ranges
ADDABLE_KEYS = ("plots", "eval_only", "rebuild", "study.params.*")


def _addable(key: str) -> bool:
    return any(key == k or (k.endswith(".*") and key.startswith(k[:-1])) for k in ADDABLE_KEYS)


def _check_override_forms(overrides: list[str]) -> None:
    """Refuse, before composing, the override forms osdbench would otherwise take silently or fail on later:
    deletions (every key is read), Hydra's own ``hydra.*`` keys (osdbench composes; no Hydra job runs) and
    additions of keys nothing reads (a typo)."""
    for ov in overrides:
        m = re.match(r"^(~|\+\+|\+)?([^=~+][^=]*?)(=.*)?$", ov)
        if not m:
            continue
        prefix, key = m.group(1) or "", m.group(2).strip()
        if key == "hydra" or key.startswith("hydra."):
            raise ConfigError(f"override {ov!r}: osdbench does not read Hydra's own hydra.* keys (it composes "
                              "configs/ with Hydra's compose API; no Hydra job, run dir or sweeper runs); drop it")
        if prefix == "~":
            raise ConfigError(f"override {ov!r}: deleting a key is not supported (osdbench reads every key of its "
                              f"config); set it instead, e.g. {key}=VALUE")
        if prefix in ("+", "++") and key not in GROUPS and not _addable(key):
            raise ConfigError(f"override {ov!r}: osdbench reads no key '{key}', so adding it would change nothing; "
                              f"check the spelling (drop the + to set a key that exists; keys that may be added: "
                              f"{', '.join(ADDABLE_KEYS)})")


def _check_group_overrides(overrides: list[str]) -> None:
    _check_override_forms(overrides)
    for ov in overrides:
        m = re.match(r"^[+~]?([A-Za-z_]+)=(.*)$", ov)
        if not m or m.group(1) not in GROUPS:
            continue
        group, option = m.group(1), m.group(2)
        if option == "null" and group in ("ablation", "study", "launcher"):
            continue
        options = group_options(group)
        if option not in options:
            raise ConfigError(f"unknown {group} {option!r}; valid {group} choices: {', '.join(options)}")


def compose(overrides: list[str] | None = None, config_name: str = "config") -> DictConfig:
    """Compose the root config with Hydra overrides (``group=option``, ``a.b=value``, ``+new=1``).

    Each composition is kept for the process (a fresh copy is returned every time): Hydra takes ~0.3 s a
    compose and sweeps, tools and tests compose the same lines many times. The key holds the config files'
    modification times and the ``OSDBENCH_*`` environment the YAML reads, so an edit or a changed variable
    composes again."""
    overrides = list(overrides or [])
    _check_group_overrides(overrides)
    return copy.deepcopy(_compose_kept(tuple(overrides), config_name, _configs_stamp()))


def _configs_stamp() -> tuple:
    """What a composition depends on besides its arguments: the config folder, its files' modification times,
    and the environment variables the YAML interpolates (``oc.env:OSDBENCH_*``)."""
    folder = config_dir()
    files = tuple((str(p), p.stat().st_mtime_ns) for p in sorted(folder.rglob("*.yaml")))
    env = tuple(sorted((k, v) for k, v in os.environ.items() if k.startswith("OSDBENCH_")))
    return str(folder), files, env


@functools.lru_cache(maxsize=256)
def _compose_kept(overrides: tuple[str, ...], config_name: str, _stamp: tuple) -> DictConfig:
    return _compose(list(overrides), config_name)


def _compose(overrides: list[str], config_name: str) -> DictConfig:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import ConfigCompositionException, MissingConfigException, OverrideParseException

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
            cfg = hydra_compose(config_name=config_name, overrides=overrides)
    except OverrideParseException as e:
        raise ConfigError(f"cannot parse override: {str(e).splitlines()[0]}") from None
    except MissingConfigException as e:
        raise ConfigError(str(e).splitlines()[0]) from None
    except yaml.YAMLError as e:  # a config file that is not valid YAML: name the file and the line
        mark = getattr(e, "problem_mark", None)
        where = f"{mark.name}:{mark.line + 1}" if mark else "a config file"
        raise ConfigError(f"{where}: not valid YAML ({getattr(e, 'problem', None) or e})") from None
    except ConfigCompositionException as e:
        msg = str(e)
        key = re.search(r"Could not override '([^']+)'", msg) or re.search(r"Key '([^']+)' is not in struct", msg)
        if key:
            parent = key.group(1).rsplit(".", 1)
            raise ConfigError(_unknown_key_message(overrides, key.group(1), parent)) from None
        raise ConfigError(msg.splitlines()[0]) from None
    finally:
        GlobalHydra.instance().clear()
    _resolve(cfg)
    from osdbench.plumbing.config_schema import validate

    problems = validate(cfg) + _unknown_eval_dataset(cfg)
    if problems:
        raise ConfigError("\n".join(problems))
    return cfg


def _unknown_eval_dataset(cfg: DictConfig) -> list[str]:
    """``eval_dataset`` names a dataset option (checked here, at compose time, not after a row has trained)."""
    name = cfg.get("eval_dataset")
    options = group_options("dataset")
    if name is None or name in options:
        return []
    return [f"config key 'eval_dataset': unknown dataset {name!r}; valid dataset choices: {', '.join(options)}"]


def _resolve(cfg: DictConfig) -> None:
    """``OmegaConf.resolve`` with an interpolation that names no key (``${nope}``) as one line naming the key."""
    from omegaconf.errors import InterpolationResolutionError

    try:
        OmegaConf.resolve(cfg)
    except InterpolationResolutionError as e:
        key = getattr(e, "full_key", None) or _unresolvable_key(cfg) or "?"
        raise ConfigError(f"config key '{key}': {str(e).splitlines()[0]}; an interpolation ${{...}} must name "
                          "an existing key (e.g. ${dataset.fps}) or a resolver osdbench registers, or give a "
                          "plain value") from None


def _unresolvable_key(node, path: str = "") -> str | None:
    """The dotted key of the first value of ``node`` whose interpolation cannot be resolved."""
    from omegaconf import ListConfig
    from omegaconf.errors import InterpolationResolutionError

    keys = range(len(node)) if isinstance(node, ListConfig) else list(node.keys())
    for k in keys:
        key = f"{path}.{k}" if path else str(k)
        try:
            value = node[k]
        except InterpolationResolutionError:
            return key
        if isinstance(value, (DictConfig, ListConfig)):
            found = _unresolvable_key(value, key)
            if found:
                return found
    return None


def _unknown_key_message(overrides: list[str], key: str, parts: list[str]) -> str:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    # re-compose with the group selections only, to list the valid keys at that level
    groups = [o for o in overrides if o.split("=", 1)[0] in GROUPS]
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
        base = hydra_compose(config_name="config", overrides=groups)
    GlobalHydra.instance().clear()
    node = OmegaConf.select(base, parts[0]) if len(parts) == 2 else base
    where = f"under '{parts[0]}'" if len(parts) == 2 else "at the top level"
    valid = ", ".join(sorted(node.keys())) if isinstance(node, DictConfig) else "(not a section)"
    return f"unknown config key '{key}'; valid keys {where}: {valid} (use +{key}=... to add a new key)"


def to_yaml(cfg: DictConfig) -> str:
    return OmegaConf.to_yaml(cfg)
