"""Component registries: configs build components by name.

    @FILTERS.register("median")
    class MedianFilter(Filter): ...

    FILTERS.build(cfg.filter)          # cfg.filter.name == "median"; other keys are keyword arguments

A component's YAML is its only source of defaults: constructors take every key of it and have no defaults of
their own. What a component needs from the system it is part of (sizes, another group's choice) it names in
a class attribute ``requires``; :meth:`Registry.build` takes those from ``provided``.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from typing import Any, Callable

from osdbench.plumbing.config import ConfigError


class ComponentError(ConfigError):
    """A component's config does not fit its constructor or the schema; the message is one line per problem."""


class Registry:
    def __init__(self, kind: str, section: str):
        self.kind = kind
        self.section = section  # the config group whose rules apply (osdbench/plumbing/config_schema.py)
        self._items: dict[str, Callable] = {}

    def register(self, name: str):
        def deco(obj):
            if name in self._items and self._items[name] is not obj:
                raise ValueError(f"{self.kind} {name!r} is registered twice ({self._items[name]} and {obj})")
            self._items[name] = obj
            return obj

        return deco

    def names(self) -> list[str]:
        return sorted(self._items)

    def get(self, name: str) -> Callable:
        if name not in self._items:
            raise KeyError(f"unknown {self.kind} {name!r}; registered: {', '.join(self.names())}")
        return self._items[name]

    def build(self, cfg: Any, provided: dict | None = None):
        """Build from a mapping with a ``name`` key: its keys (``name`` included where the constructor takes
        it) and the ``requires`` values from ``provided`` are passed as keyword arguments, after the schema's
        rules for this section. An unknown or missing key raises :class:`ComponentError` naming it."""
        from osdbench.plumbing.config_schema import validate_section

        params = dict(cfg)
        cls = self.get(params["name"])
        problems = validate_section(self.section, params)
        if problems:
            raise ComponentError("\n".join(problems))
        for key in getattr(cls, "requires", ()):
            if provided is None or key not in provided:
                raise ComponentError(f"{self.kind} {params['name']!r} needs {key!r} from the system it is part of")
            params[key] = provided[key]
        accepted = inspect.signature(cls.__init__).parameters
        if "name" not in accepted:
            params.pop("name")
        unknown = sorted(set(params) - set(accepted))
        missing = sorted(k for k, p in accepted.items() if k != "self" and p.default is p.empty and k not in params)
        if unknown or missing:
            raise ComponentError(f"{self.section} {cfg['name']!r}: "
                                 + "; ".join(([f"unknown key(s) {', '.join(unknown)}"] if unknown else [])
                                             + ([f"missing key(s) {', '.join(missing)}"] if missing else []))
                                 + f" (the keys of configs/{self.section}/{cfg['name']}.yaml)")
        return cls(**params)

    def __contains__(self, name: str) -> bool:
        return name in self._items


def import_submodules(package: str) -> None:
    """Import every module of ``package`` so their ``@register`` decorators run."""
    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{package}.{info.name}")


FILTERS = Registry("filter", "filter")
DYNAMICS = Registry("dynamics", "dynamics")
DATASETS = Registry("dataset", "dataset")
